"""What the built-in vehicle hands to its runner: a message and the link it goes to."""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2


@dataclass(frozen=True)
class Out:
    """One outgoing message: `link` None means every link; `raw` forwards bytes unchanged."""

    msg: mavlink2.MAVLink_message | None
    link: int | None = None
    raw: bytes | None = None
    exclude_link: int | None = None
