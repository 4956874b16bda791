"""The arrows between the packages (docs/architecture.md): no import circle between any two
modules of core/ and canopen/ (imports inside functions count: a lazy import only hides a
circle), core never imports app or Qt, canopen never imports core or app."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("core", "canopen")
QT = ("PySide6", "shiboken6", "PyQt5", "PyQt6", "pyqtgraph", "OpenGL", "app")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _type_checking_only(node: ast.AST, parents: dict) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return True
    return False


def imports_of(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every module ``name`` imports (top-level names for outside packages; for ours the module
    itself, or the package when a name is taken from its ``__init__``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)) or _type_checking_only(node, parents):
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                found.add(alias.name if alias.name in modules else alias.name.split(".")[0])
            continue
        if node.level:
            base = package.split(".")
            base = base[: len(base) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module
        for alias in node.names:
            sub = f"{target}.{alias.name}"
            if sub in modules:
                found.add(sub)
            elif target in modules:
                found.add(target)
            else:
                found.add(target.split(".")[0])
    found.discard(name)
    return found


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_walk_sees_the_imports_it_must_see(tmp_path):
    """The checker itself: it finds relative, lazy and ``from package import module`` imports,
    skips ``if TYPE_CHECKING:`` ones, and finds a circle when there is one."""
    g = _graph()
    assert "canopen.errors" in g["canopen.sdo_client"]                  # from .errors import ...
    assert "canopen.clock" in g["core.planning.base"]                   # from canopen import clock
    assert "numpy" in g["core.motion.checker"]
    probe = tmp_path / "probe.py"
    probe.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from core.world import model\n"
                     "def f():\n    from core.world import geometry\n    import canopen.clock\n"
                     "from .. import nmt\n", encoding="utf-8")
    modules = _modules()
    assert imports_of("canopen.devices.probe", probe, modules) == {"typing", "core.world.geometry", "canopen.clock",
                                                                   "canopen.nmt"}
    assert _circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


#: circles known and left to their package's owner, each with why it is there; the test fails on
#: any other circle and when one of these is gone (then delete it here)
KNOWN_CIRCLES = {
    ("core.world.maps.build", "core.world.maps.dxf"):
        "maps: build.import_map dispatches to dxf.import_dxf, which takes build's ImportOptions, MapImport "
        "and world_from_polygons (both lazily)",
}


def test_no_import_circles_in_core_and_canopen():
    circles = [tuple(c) for c in _circles(_graph())]
    new = [c for c in circles if c not in KNOWN_CIRCLES]
    assert new == [], "import circles: " + "; ".join(" <-> ".join(c) for c in new)
    assert sorted(KNOWN_CIRCLES) == sorted(circles), "a known circle is gone: delete it from KNOWN_CIRCLES"


def test_core_never_imports_app_or_qt():
    bad = {m: sorted(i for i in deps if i.split(".")[0] in QT)
           for m, deps in _graph().items() if m.startswith("core")}
    assert {m: d for m, d in bad.items() if d} == {}


def test_canopen_never_imports_core_or_app():
    bad = {m: sorted(i for i in deps if i.split(".")[0] in ("core", *QT))
           for m, deps in _graph().items() if m.startswith("canopen")}
    assert {m: d for m, d in bad.items() if d} == {}


def test_core_never_imports_the_cli():
    """The ``mrs`` command (core.cli) sits on top of core: nothing else in core imports it (the
    robot link's path jobs take their path from core.session.path_source, as the CLI does)."""
    bad = {m: sorted(i for i in deps if i == "core.cli" or i.startswith("core.cli."))
           for m, deps in _graph().items() if m.startswith("core") and not (m == "core.cli" or m.startswith("core.cli."))}
    assert {m: d for m, d in bad.items() if d} == {}
