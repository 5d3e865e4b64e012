"""The shape of the package: no import cycle between its modules nor between its packages
(the model below the transport: protean_mav.mission imports nothing of protean_mav.mavlink),
imports at module top in the library (lazy only in the command-line programs, for start-up
time), nothing imports the SITL as a top-level ``sitl``, each attribute of the SITL's
VehicleState written by one service only (its declared owner), and no module over about
400 lines unless its docstring says why (explicit, short allow-lists)."""

from __future__ import annotations

import ast
import functools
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
    "protean_mav/adversary/assess.py",
    "protean_mav/mavlink/ftp/client.py",
    "protean_mav/mavlink/mission_protocol/client.py",
    "protean_mav/mission/geojson.py",
    "protean_mav/paper/figures.py",
    "protean_mav/planning/planner.py",
    "protean_mav/sim/closed_form.py",
    "protean_mav/sim/tangentbug.py",
}
WHY = "longer than 400 lines because"


@functools.cache  # the tree does not change during a run; walking it once is enough
def _package_files() -> tuple[Path, ...]:
    """Every .py file of the package, through its symlinks (protean_mav/sitl is the
    repository's sitl/ folder), named by its path inside the package."""
    out = []
    for folder, dirs, files in os.walk(PACKAGE, followlinks=True):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        out += [Path(folder) / f for f in sorted(files) if f.endswith(".py")]
    return tuple(out)


@functools.cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


@functools.cache
def _modules() -> dict[str, Path]:
    out = {}
    for p in _package_files():
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


@functools.cache
def import_graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports anywhere in its code (module level or in
    a function: a lazy import is a dependency too)."""
    mods = _modules()
    graph: dict[str, set[str]] = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(_tree(path)):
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
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import):
            yield from ((node.lineno, a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level:
            yield node.lineno, node.module or ""


def test_nothing_imports_the_sitl_as_a_top_level_package():
    """It is protean_mav.sitl; ``import sitl`` (the checkout's folder on sys.path) would load
    a second copy of every SITL module beside it."""
    found = [f"{path.relative_to(ROOT)}:{line}"
             for path in list(_package_files()) + sorted((ROOT / "tests").glob("*.py"))
             + sorted((ROOT / "bench").glob("*.py"))
             for line, name in absolute_imports(path) if name == "sitl" or name.startswith("sitl.")]
    assert found == []


def long_module_problems(texts: dict[str, str], allowed: set[str]) -> list[str]:
    """What is wrong with the modules' lengths: one over LINE_LIMIT lines not in ``allowed``,
    one allowed whose docstring does not say why (WHY), one allowed but no longer long."""
    long = {rel for rel, text in texts.items() if len(text.splitlines()) > LINE_LIMIT}
    out = [f"{rel}: over {LINE_LIMIT} lines and not allowed" for rel in sorted(long - allowed)]
    out += [f"{rel}: allowed but no longer long (drop it)" for rel in sorted(allowed - long)]
    for rel in sorted(long & allowed):
        doc = ast.get_docstring(ast.parse(texts[rel])) or ""
        if WHY not in " ".join(doc.split()):
            out.append(f"{rel}: its docstring does not say why it is long")
    return out


def test_no_long_module_without_a_reason():
    texts = {p.relative_to(ROOT).as_posix(): p.read_text(encoding="utf-8")
             for p in _modules().values()}
    assert long_module_problems(texts, LONG_MODULES) == []


def test_the_length_check_catches_a_long_module():
    body = "x = 1\n" * LINE_LIMIT
    texts = {"a.py": '"""Short."""\n' + body, "b.py": f'"""{WHY} it must."""\n' + body,
             "c.py": body[:60]}
    assert long_module_problems(texts, {"b.py", "c.py"}) == [
        "a.py: over 400 lines and not allowed", "c.py: allowed but no longer long (drop it)"]
    assert long_module_problems(texts, {"a.py", "b.py"}) == [
        "a.py: its docstring does not say why it is long"]


#: Imports that stay inside functions in the library, each with why.
LAZY_IMPORTS: dict[tuple[str, str], str] = {
    ("protean_mav/mavlink/link.py", "pymavlink"):
        "MAVLINK20=1 must be in the environment before pymavlink is first imported",
    ("protean_mav/encryption.py", "cryptography"):
        "110 ms to import, for every command that reads a key; needed only to unlock a "
        "passphrase-protected SSH identity",
    ("protean_mav/encryption.py", "pyrage"):
        "2-7 ms of every command that reads a key (a first `replay --at`: BENCHMARKS.md, "
        "endless section); needed only to seal or open an encrypted one",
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
            tree = _tree(path)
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


# -- the SITL: one owner per attribute of the VehicleState ------------------------------------
SITL = ROOT / "sitl"


def _is_state(node: ast.AST, aliases: set[str]) -> bool:
    """``state``, ``<anything>.state`` or a local name bound to one of them."""
    if isinstance(node, ast.Name):
        return node.id == "state" or node.id in aliases
    return isinstance(node, ast.Attribute) and node.attr == "state"


def _assigned(targets, values, aliases: set[str]):
    """(target, value) pairs of an assignment, tuples unpacked pairwise."""
    for t in targets:
        if isinstance(t, ast.Tuple) and isinstance(values, ast.Tuple) \
                and len(t.elts) == len(values.elts):
            yield from zip(t.elts, values.elts)
        else:
            yield t, values


def state_writes(sources: dict[str, str], attributes: set[str]) -> dict[str, set[str]]:
    """attribute -> the modules whose code writes it on a VehicleState: ``state.a = ``,
    ``self.state.a += ``, ``st.a = `` after ``st = self.state`` (in the same function), or
    ``setattr(state, "a", ...)``."""
    out: dict[str, set[str]] = {}
    for module, text in sources.items():
        for fn in ast.walk(ast.parse(text)):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            aliases: set[str] = set()
            for node in ast.walk(fn):
                pairs: list = []
                if isinstance(node, ast.Assign):
                    pairs = list(_assigned(node.targets, node.value, aliases))
                    for t, v in pairs:
                        if isinstance(t, ast.Name) and _is_state(v, aliases):
                            aliases.add(t.id)
                elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
                    pairs = [(node.target, node.value)]
                elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                      and node.func.id == "setattr" and len(node.args) >= 2
                      and isinstance(node.args[1], ast.Constant)):
                    pairs = [(ast.Attribute(value=node.args[0], attr=node.args[1].value), None)]
                for t, _v in pairs:
                    if (isinstance(t, ast.Attribute) and t.attr in attributes
                            and _is_state(t.value, aliases)):
                        out.setdefault(t.attr, set()).add(module)
    return out


def ownership_violations(writes: dict[str, set[str]], owners: dict[str, str]) -> list[str]:
    return [f"VehicleState.{a} is written by {sorted(mods)}; its owner is {owners[a]!r}"
            for a, mods in sorted(writes.items()) if mods - {owners[a]}]


def _sitl_sources() -> dict[str, str]:
    return {p.stem: p.read_text(encoding="utf-8") for p in sorted(SITL.glob("*.py"))}


def test_each_vehicle_state_attribute_is_written_by_its_owner_only():
    from protean_mav.sitl.state import owners

    own = owners()
    writes = state_writes(_sitl_sources(), set(own))
    assert ownership_violations(writes, own) == []
    # the checker sees the real writers (a check that found nothing would pass vacuously)
    assert writes["armed"] == {"flight"} and writes["steps"] == {"flight"}
    assert writes["mission_state"] == {"mission"} and writes["mission_current"] == {"mission"}
    assert set(own.values()) <= {p.stem for p in SITL.glob("*.py")}  # owners are modules


def test_the_ownership_check_catches_a_second_writer():
    """A synthetic vehicle: telemetry sets ``armed`` beside flight control, once through an
    alias and once with ``setattr``; both are caught."""
    flight = "class F:\n    def arm(self):\n        self.state.armed = True\n"
    telemetry = ("class T:\n    def oops(self):\n        st, dt = self.state, 1\n"
                 "        st.armed = False\n        st.steps += 1\n")
    other = "def f(state):\n    setattr(state, 'mission_state', 5)\n"
    own = {"armed": "flight", "steps": "flight", "mission_state": "mission"}
    writes = state_writes({"flight": flight, "telemetry": telemetry, "other": other}, set(own))
    assert writes == {"armed": {"flight", "telemetry"}, "steps": {"telemetry"},
                      "mission_state": {"other"}}
    assert ownership_violations(writes, own) == [
        "VehicleState.armed is written by ['flight', 'telemetry']; its owner is 'flight'",
        "VehicleState.mission_state is written by ['other']; its owner is 'mission'",
        "VehicleState.steps is written by ['telemetry']; its owner is 'flight'"]


# -- MAVLink numbers: from pymavlink's dialect or the one constants module, never typed in ----
_MAVLINK_NAME = ("MAV_", "MAVLINK_", "_MAV_")
_COMPARED_FIELDS = {"command", "result", "frame", "mission_type", "autopilot"}


def _int_literals(node: ast.AST) -> bool:
    """An int literal, or a tuple/set/list of them (``x in (0, 5)``)."""
    if isinstance(node, ast.Constant):
        return type(node.value) is int
    return isinstance(node, (ast.Tuple, ast.Set, ast.List)) and bool(node.elts) \
        and all(_int_literals(e) for e in node.elts)


def typed_mavlink_numbers(trees: dict[str, ast.Module]) -> list[str]:
    """Where a MAVLink number is typed by hand: ``MAV_X = 3``, ``command_long_send(s, c,
    512, ...)``, ``heartbeat_send(6, 8, ...)``, ``msg.command == 16``, ``msg.result in (0,
    5)``."""
    out = []
    for module, tree in trees.items():
        for node in ast.walk(tree):
            bad = None
            if isinstance(node, ast.Assign) and _int_literals(node.value):
                bad = next((t.id for t in node.targets if isinstance(t, ast.Name)
                            and t.id.startswith(_MAVLINK_NAME)), None)
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                f, args = node.func.attr, node.args
                if f == "command_long_send" and len(args) > 2 and _int_literals(args[2]):
                    bad = f
                elif f == "heartbeat_send" and args and all(map(_int_literals, args[:2])):
                    bad = f
            elif isinstance(node, ast.Compare) and isinstance(node.left, ast.Attribute) \
                    and node.left.attr in _COMPARED_FIELDS \
                    and any(_int_literals(c) for c in node.comparators):
                bad = f".{node.left.attr}"
            if bad is not None:
                out.append(f"{module}:{node.lineno} {bad}")
    return out


#: The one module whose numbers are written out: pymavlink's dialect costs 60-115 ms to import,
#: and the planner and replay need only these; tests/test_mavlink_enums.py pins each to it.
NUMBERS_MODULE = "protean_mav/mission/mavlink_enums.py"


def test_no_mavlink_number_is_typed_by_hand():
    trees = {p.relative_to(ROOT).as_posix(): _tree(p) for p in _package_files()}
    del trees[NUMBERS_MODULE]  # KeyError if it moved: then move this line with it
    assert typed_mavlink_numbers(trees) == []


def external_closure(roots: tuple[str, ...]) -> set[str]:
    """Every absolute non-package import (``numpy``, ``pymavlink.dialects``, ...) reached from
    ``roots`` through the package's own imports, lazy ones included."""
    graph, mods = import_graph(), _modules()
    seen, todo = set(), list(roots)
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += graph[m]
    return {name for m in seen for _, name in absolute_imports(mods[m])
            if not name.startswith("protean_mav")}


def test_planning_and_replay_do_not_load_pymavlink():
    """`plan` and a first `replay --at` of a lap need the model's numbers, not the dialect."""
    reached = external_closure(("protean_mav.planning.plan_mission",
                                "protean_mav.planning.endless_laps",
                                "protean_mav.planning.replay"))
    assert "numpy" in reached and "pyproj" in reached  # the walk reaches the libraries
    assert sorted(n for n in reached if n.startswith("pymavlink")) == []


def test_the_number_check_catches_each_way_of_typing_one():
    text = ("MAV_CMD_REQUEST_MESSAGE = 512\n_MAV_TYPES = frozenset()\n"
            "def f(link, msg):\n    link.mav.command_long_send(1, 1, 512, 0, 33, 0, 0, 0, 0, 0, 0)\n"
            "    link.mav.heartbeat_send(6, 8, 0, 0, 0)\n"
            "    return msg.command == 16 or msg.result not in (0, 5) or msg.seq == 3\n")
    assert typed_mavlink_numbers({"m.py": ast.parse(text)}) == [
        "m.py:1 MAV_CMD_REQUEST_MESSAGE", "m.py:4 command_long_send", "m.py:5 heartbeat_send",
        "m.py:6 .command", "m.py:6 .result"]
