"""The package layout as a rule: the core imports no I/O, and imports go one way with no cycle.

Read from the source (ast), so a lazy import inside a function counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "genex_companion"

# The sans-I/O companion core and the pure pieces it runs (time passed in).
PURE = {
    "genex_companion.runtime.companion",
    "genex_companion.runtime.outputs",
    "genex_companion.runtime.authority",
    "genex_companion.runtime.engagement",
    "genex_companion.runtime.planning",
    "genex_companion.runtime.statemachine",
    "genex_companion.runtime.telemetry",
    "genex_companion.runtime.control",
    "genex_companion.runtime.flightplan",
    "genex_companion.runtime.obstacles",
    "genex_companion.runtime.clock",
    "genex_companion.runtime.loss",
}
# Never imported by the core itself (the shared codec is passed in as an object).
IO_MODULES = {
    "asyncio",
    "socket",
    "selectors",
    "logging",
    "structlog",
    "threading",
    "multiprocessing",
    "subprocess",
    "signal",
    "time",
    "pymavlink",
}
# Nowhere reachable from the core; asyncio only in the adapters that sit beside their pure
# parts (the core uses OriginRequest and FenceDownload, never resolve_keepout, download_fence
# or fetch_fence, whose function-level import of the transport is what reaches it).
TRANSITIVE_IO = IO_MODULES - {"asyncio", "time", "pymavlink"}
ASYNC_ADAPTERS = {
    "genex_companion.runtime.keepout",
    "genex_companion.mavlink.fence",
    "genex_companion.mavlink.transport",
}
# Reached, never called by the core: config.py validates connection.allow_from with
# transport.AllowList (address parsing only). A pure home for AllowList would remove this line.
REACHED_NOT_CALLED = {"genex_companion.mavlink.transport"}
# The runner and its helpers: only the runner's side (and the commands) may import them.
RUNNER = {
    "genex_companion.runtime.daemon",
    "genex_companion.runtime.tlog",
    "genex_companion.runtime.logs",
    "genex_companion.runtime.sdnotify",
    "genex_companion.runtime.timerfd",
    "genex_companion.runtime.worker",
}
# Layers, bottom up: a module imports only from its own layer or below.
LAYERS = [
    ("genex_companion.core",),
    (
        "genex_companion.files",
        "genex_companion.frames",
        "genex_companion.geodesy",
        "genex_companion.mission",
        "genex_companion.mavlink",
        "genex_companion.flightlog",
        "genex_companion.plotting",
        "genex_companion.qgc_plan",
    ),
    ("genex_companion.runtime",),
    ("genex_companion.commands",),
    ("genex_companion.cli", "genex_companion.__main__"),
]


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str) -> tuple[set[str], set[str]]:
    """(internal modules, external top-level packages) that module `name` imports."""
    tree = ast.parse(MODULES[name].read_text())
    internal: set[str] = set()
    external: set[str] = set()
    package = name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        for t in targets:
            if t.startswith("genex_companion"):
                while t and t not in MODULES:
                    t = t.rpartition(".")[0]
                if t and t != "genex_companion" and t != name:
                    internal.add(t)
            elif t and t != "__future__":
                external.add(t.split(".")[0])
    return internal, external


GRAPH = {name: _imports(name) for name in MODULES}


def _layer(name: str) -> int:
    for k, prefixes in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            return k
    raise AssertionError(f"{name} is in no layer: add it to LAYERS")


def _reachable(start: set[str]) -> set[str]:
    seen: set[str] = set()
    todo = list(start)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo += GRAPH[m][0]
    return seen


def test_the_core_imports_no_io():
    # GIVEN the core's modules  THEN none imports asyncio, sockets, logging, time, pymavlink...
    assert set(MODULES) >= PURE
    for name in sorted(PURE):
        bad = GRAPH[name][1] & IO_MODULES
        assert not bad, f"{name} imports {sorted(bad)}"
        assert not GRAPH[name][0] & RUNNER, f"{name} imports the runner"


def test_nothing_the_core_reaches_does_io():
    # GIVEN every project module the core imports, directly or not  THEN none opens sockets,
    # logs or starts threads/processes; asyncio only in the two listed adapters
    for name in sorted(_reachable(PURE) - REACHED_NOT_CALLED):
        bad = GRAPH[name][1] & TRANSITIVE_IO
        assert not bad, f"{name} (reached from the core) imports {sorted(bad)}"
        assert name not in RUNNER, name
        if name not in ASYNC_ADAPTERS:
            assert "asyncio" not in GRAPH[name][1], f"{name} (reached from the core) is async"


def test_imports_go_one_way_between_layers():
    # GIVEN the layers core < model and protocol < runtime < commands < cli
    # THEN no module imports from a layer above its own
    for name, (internal, _) in GRAPH.items():
        if name == "genex_companion":
            continue
        for dep in internal:
            assert _layer(dep) <= _layer(name), f"{name} imports {dep} from a layer above"


def test_there_is_no_import_cycle():
    # GIVEN the module import graph  THEN it is acyclic (depth-first search finds no back edge)
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for dep in sorted(GRAPH[m][0]):
            if state.get(dep) == 1:
                raise AssertionError("import cycle: " + " -> ".join([*path, m, dep]))
            if dep not in state:
                visit(dep, [*path, m])
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m, [])
