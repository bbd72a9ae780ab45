# syntax=docker/dockerfile:1
# genex-companion in a container: the daemon as entrypoint, config and missions under
# /etc/genex-companion (mount your own), running as an unprivileged user in group dialout.
#
#   docker build -t genex-companion .
#   docker run --rm --init --network host \
#     -v "$PWD/site:/etc/genex-companion:ro" genex-companion        # UDP (mavlink-router, SITL)
#   docker run --rm --init --device /dev/ttyACM0 -v "$PWD/site:/etc/genex-companion:ro" \
#     genex-companion run --config /etc/genex-companion/companion.yaml \
#     --mission /etc/genex-companion/mission.yaml --connect serial:/dev/ttyACM0:921600
#
# See docs/deployment.md.

FROM python:3.11-slim AS build
WORKDIR /src
# Only what the wheel needs (pyproject's readme is README.md).
COPY pyproject.toml README.md ./
COPY genex_companion ./genex_companion
COPY sitl ./sitl
RUN pip wheel --no-cache-dir --wheel-dir /wheels .

FROM python:3.11-slim
LABEL org.opencontainers.image.title="genex-companion" \
      org.opencontainers.image.description="GENEX guidance companion for PX4 and ArduPilot over MAVLink" \
      org.opencontainers.image.licenses="MIT"
ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    GENEX_HEALTH_FILE=/tmp/genex-companion.health
# All dependencies come from the build stage's wheels: no network, no compiler in this stage.
RUN --mount=type=bind,from=build,source=/wheels,target=/wheels \
    pip install --no-cache-dir --no-index --find-links=/wheels /wheels/genex_companion-*.whl \
 && useradd --system --uid 10001 --user-group --groups dialout \
      --home-dir /var/lib/genex-companion --create-home --shell /usr/sbin/nologin genex
COPY config/companion.yaml /etc/genex-companion/companion.yaml
# Examples only: the default command's /etc/genex-companion/mission.yaml is not shipped (an
# example flown where the operator expected their own mission would avoid the wrong obstacles).
# Without it the daemon exits 2 once with one line saying what to mount; run with
# --restart on-failure:3 so a bad mount is not retried for ever (docker cannot skip exit 2).
COPY config/missions /etc/genex-companion/missions
# Numeric, so Kubernetes' runAsNonRoot can check it; uid 10001 is `genex`, in group dialout.
USER 10001
WORKDIR /var/lib/genex-companion
VOLUME ["/var/lib/genex-companion"]
# The daemon refreshes $GENEX_HEALTH_FILE from its guidance loop each second: a missing or stale
# file means the daemon is gone, not yet up, or its loop is hung.
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
  CMD ["python", "-m", "genex_companion.runtime.sdnotify", "--check", "/tmp/genex-companion.health", "--max-age-s", "5"]
# Engage mode comes from the config (default operator): a restarted container never resumes a
# mission by itself.
ENTRYPOINT ["genex-companion"]
CMD ["run", "--config", "/etc/genex-companion/companion.yaml", "--mission", "/etc/genex-companion/mission.yaml", "--engage", "operator"]
