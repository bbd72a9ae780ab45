"""Command-line entry point: `genex-companion <command> ...`.

Each command lives in its own module under `genex_companion.commands` and exposes
`add_arguments(parser)` and `run(args) -> int`. Modules are imported lazily so that
`--help` and light commands start fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("genex_companion.commands.simulate", "fly a mission offline and write results"),
    "run": ("genex_companion.commands.run", "fly a mission over MAVLink (the daemon)"),
    "check": ("genex_companion.commands.check", "validate and plan a mission, report flyability"),
    "plot": ("genex_companion.commands.plot", "picture of a flight from a truth CSV or a .tlog"),
    "campaign": (
        "genex_companion.commands.campaign",
        "fly many seeded random maps through the daemon's path and report",
    ),
    "import-plan": (
        "genex_companion.commands.import_plan",
        "turn a QGroundControl .plan geofence into a mission file",
    ),
}

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, object]]:
    parser = argparse.ArgumentParser(
        prog="genex-companion",
        description="GENEX optimal guidance with obstacle avoidance for PX4 and ArduPilot.",
    )
    from genex_companion import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules: dict[str, object] = {}
    for name, (module_name, help_text) in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:  # an absent command module must not break the others
            if exc.name != module_name:
                raise
            continue
        doc = (module.__doc__ or help_text).strip()
        p = sub.add_parser(
            name,
            help=help_text,
            description=doc,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        modules[name] = module
    return parser, modules


def main(argv: list[str] | None = None) -> int:
    parser, modules = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return EXIT_USAGE
    return int(modules[args.command].run(args))


if __name__ == "__main__":
    sys.exit(main())
