"""The shape of the package: no import cycle between its modules nor between its packages
(the model below the transport: protean_mav.mission imports nothing of protean_mav.mavlink),
imports at module top in the library (lazy only in the command-line programs, for start-up
time), nothing imports the SITL as a top-level ``sitl``, and no module over about 400 lines
unless its docstring says why (explicit, short allow-lists)."""

from __future__ import annotations

import ast
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "protean_mav"

#: Cycles known today, each with why it is still there. The test fails when one is gone
#: too, so the list cannot go stale.
KNOWN_CYCLES: dict[frozenset, str] = {}

LINE_LIMIT = 400
#: Modules allowed over LINE_LIMIT; each docstring carries the sentence saying why.
LONG_MODULES = {
    "protean_mav/mavlink/mission_protocol/client.py",
    "protean_mav/mission/geojson.py",
    "protean_mav/paper/figures.py",
    "protean_mav/sim/tangentbug.py",
}
WHY = "longer than 400 lines because"


def _package_files() -> list[Path]:
    """Every .py file of the package, through its symlinks (protean_mav/sitl is the
    repository's sitl/ folder), named by its path inside the package."""
    out = []
    for folder, dirs, files in os.walk(PACKAGE, followlinks=True):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        out += [Path(folder) / f for f in sorted(files) if f.endswith(".py")]
    return out


def _modules() -> dict[str, Path]:
    out = {}
    for p in _package_files():
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def import_graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports anywhere in its code (module level or in
    a function: a lazy import is a dependency too)."""
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod
                           for a in node.names]
            for t in targets:
                while t and t not in mods:  # a name inside a module: the module
                    t = t.rpartition(".")[0]
                if t and t != name and t != "protean_mav":
                    deps.add(t)
        graph[name] = deps
    return graph


def cycles(graph: dict[str, set[str]]) -> list[frozenset]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[frozenset] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(g) == [frozenset({"a", "b", "c"})]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_sees_relative_and_lazy_imports():
    g = import_graph()
    assert "protean_mav.planning.planner" in g["protean_mav.planning.plan_mission"]  # from .planner
    assert "protean_mav.sim.fto" in g["protean_mav.sim.offline"]  # inside a function
    assert "protean_mav.paper.evaluate" in g["protean_mav.cli.evaluate"]  # from ..paper.evaluate
    assert "protean_mav.sim.follower" in g["protean_mav.sitl.vehicle"]  # the symlinked SITL


def test_no_import_cycle_between_modules():
    found = set(cycles(import_graph()))
    assert found == set(KNOWN_CYCLES), (
        f"new cycles: {[sorted(c) for c in found - set(KNOWN_CYCLES)]}; "
        f"gone (drop them from KNOWN_CYCLES): {[sorted(c) for c in set(KNOWN_CYCLES) - found]}")


def package_of(module: str, rooms: bool = False) -> str:
    """The package a module belongs to: the package it sits in (with ``rooms``, the
    first-level package under protean_mav: protean_mav.mavlink for
    protean_mav.mavlink.ftp.server). A module directly in protean_mav (errors, fileio) is
    its own node: they import nothing of the package."""
    parts = module.split(".")
    if len(parts) <= 2:
        return module
    if rooms:
        return ".".join(parts[:2])
    return module if module in _packages() else ".".join(parts[:-1])


def _packages() -> set[str]:
    return {name for name, path in _modules().items() if path.name == "__init__.py"}


def package_graph(graph: dict[str, set[str]], of) -> dict[str, set[str]]:
    """The module graph folded onto packages (``of(module)``): package -> the packages its
    modules import, itself left out."""
    out: dict[str, set[str]] = {}
    for mod, deps in graph.items():
        p = of(mod)
        out.setdefault(p, set())
        for d in deps:
            q = of(d)
            out.setdefault(q, set())
            if q != p:
                out[p].add(q)
    return out


def test_the_package_fold_finds_a_cycle_no_module_cycle_shows():
    """The cycle issue 18 found: the model (items) imported a mavlink constants module while
    the mavlink modules import items. No two *modules* import each other, so the module
    check is silent; folded onto packages the cycle appears."""
    modules = {
        "protean_mav.mission.items": {"protean_mav.mavlink.mission_protocol.constants"},
        "protean_mav.mavlink.mission_protocol.constants": set(),
        "protean_mav.mavlink.mission_protocol.codec": {"protean_mav.mission.items"},
        "protean_mav.mavlink.upload": {"protean_mav.mavlink.mission_protocol.codec"},
        "protean_mav.errors": set(),
    }
    assert cycles(modules) == []
    rooms = package_graph(modules, lambda m: package_of(m, rooms=True))
    assert cycles(rooms) == [frozenset({"protean_mav.mission", "protean_mav.mavlink"})]
    nested = package_graph(modules, lambda m: ".".join(m.split(".")[:-1])
                           if len(m.split(".")) > 2 else m)
    assert cycles(nested) == [frozenset({"protean_mav.mission",
                                         "protean_mav.mavlink.mission_protocol"})]
    modules["protean_mav.mission.items"] = set()  # the model owns its numbers: no cycle
    assert cycles(package_graph(modules, lambda m: package_of(m, rooms=True))) == []


def test_no_import_cycle_between_packages():
    graph = import_graph()
    for rooms in (False, True):
        found = cycles(package_graph(graph, lambda m, r=rooms: package_of(m, rooms=r)))
        assert found == [], f"package cycles ({'first level' if rooms else 'every package'}): " \
            f"{[sorted(c) for c in found]}"


def test_the_model_imports_nothing_of_the_transport():
    graph = import_graph()
    bad = sorted((m, d) for m, deps in graph.items() if m.startswith("protean_mav.mission")
                 for d in deps if d.startswith("protean_mav.mavlink"))
    assert bad == []


def absolute_imports(path: Path):
    """(line, module) of every absolute import in a file, anywhere in its code."""
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level:
            yield node.lineno, node.module or ""


def test_nothing_imports_the_sitl_as_a_top_level_package():
    """It is protean_mav.sitl; ``import sitl`` (the checkout's folder on sys.path) would load
    a second copy of every SITL module beside it."""
    found = [f"{path.relative_to(ROOT)}:{line}"
             for path in _package_files() + sorted((ROOT / "tests").glob("*.py"))
             + sorted((ROOT / "bench").glob("*.py"))
             for line, name in absolute_imports(path) if name == "sitl" or name.startswith("sitl.")]
    assert found == []


def test_no_long_module_without_a_reason():
    too_long = {}
    for path in _modules().values():
        rel = path.relative_to(ROOT).as_posix()
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > LINE_LIMIT:
            too_long[rel] = n
    assert set(too_long) == LONG_MODULES, (
        f"over {LINE_LIMIT} lines and not allowed: {sorted(set(too_long) - LONG_MODULES)}; "
        f"allowed but no longer long (drop them): {sorted(LONG_MODULES - set(too_long))}")
    for rel in LONG_MODULES:
        doc = ast.get_docstring(ast.parse((ROOT / rel).read_text(encoding="utf-8"))) or ""
        assert WHY in " ".join(doc.split()), f"{rel}: its docstring does not say why it is long"


#: Imports that stay inside functions in the library, each with why.
LAZY_IMPORTS: dict[tuple[str, str], str] = {
    ("protean_mav/mavlink/link.py", "pymavlink"):
        "MAVLINK20=1 must be in the environment before pymavlink is first imported",
    ("protean_mav/encryption.py", "cryptography"):
        "110 ms to import, for every command that reads a key; needed only to unlock a "
        "passphrase-protected SSH identity",
}


def _nested_imports(node: ast.AST, in_func: bool = False, in_try: bool = False):
    """(imported module, line) of imports inside functions, outside try blocks."""
    for child in ast.iter_child_nodes(node):
        f = in_func or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
        t = in_try or isinstance(child, ast.Try)
        if in_func and not in_try and isinstance(child, (ast.Import, ast.ImportFrom)):
            if isinstance(child, ast.ImportFrom):
                mod = "." * child.level + (child.module or "")
            else:
                mod = child.names[0].name
            yield mod, child.lineno
        yield from _nested_imports(child, f, t)


#: The command-line programs, where imports are lazy on purpose (start-up time of --help).
PROGRAMS = ("protean_mav/cli/", "protean_mav/sitl/__main__.py", "protean_mav/sitl/demo.py")


def function_level_imports() -> list[tuple[str, str, int]]:
    """(module path, imported module, line) of every import inside a function of a library
    module outside the command-line programs (``PROGRAMS``) and outside try blocks
    (optional dependencies)."""
    out = []
    for path in _modules().values():
        rel = path.relative_to(ROOT).as_posix()
        if not rel.startswith(PROGRAMS):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            out += [(rel, mod, line) for mod, line in _nested_imports(tree)]
    return out


def test_library_imports_sit_at_module_top():
    lazy = [(rel, mod, line) for rel, mod, line in function_level_imports()
            if not any(rel == r and (mod == m or mod.startswith(m + "."))
                       for r, m in LAZY_IMPORTS)]
    assert lazy == [], "imports inside library functions (move them to the top): " + ", ".join(
        f"{rel}:{line} {mod}" for rel, mod, line in lazy)


def test_no_test_module_imports_another():
    """What test modules share lives in tests/conftest.py or a helper module, imported one
    way (``from conftest import ...``, ``from upload_helpers import ...``), never from
    another test module nor as ``tests.x``."""
    found = [f"{path.name}:{line} {name}" for path in sorted((ROOT / "tests").glob("*.py"))
             for line, name in absolute_imports(path) if name.startswith(("test_", "tests"))]
    assert found == []
