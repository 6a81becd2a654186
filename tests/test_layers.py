"""The layers as a contract (issue 38 item 4): every import of the package, those inside functions
included, points down the layers; the hosts never import each other; no module imports itself back
through others (no cycle). The layers, lowest first:

- the shared base: ``errors``, ``version``, ``palette``, ``extras``, ``threads``, ``outputs``, ``log``
- ``geometry``: numpy and scipy; of ours, ``errors`` only
- ``images``: rasters, maps, previews, the texture blend (OpenImageIO in ``images.oiio`` only)
- ``model``, ``options``: the data and the options, declared once
- ``compose``, ``synthesize``: the method's two steps
- ``stage``: USD (the only ``pxr`` importer): never the job, the hosts or the command line
- ``job``: the plan, the run, the report, the session, publishing
- ``hosts``: batch, watch, hooks, pyblish, Blender: each on the job, never on another host
- the command line (``cli``, ``__main__``) and the package's lazy ``__init__`` on top
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src"
PACKAGE = SRC / "blendsynth"
#: the first component of a module's name under blendsynth -> its layer (higher imports lower)
LAYER = {
    **dict.fromkeys(("errors", "version", "palette", "extras", "threads", "outputs", "log", "_schemas"), 0),
    "geometry": 1,
    "images": 2,
    **dict.fromkeys(("model", "options"), 3),
    **dict.fromkeys(("compose", "synthesize"), 4),
    "stage": 5,
    "job": 6,
    "hosts": 7,
    **dict.fromkeys(("cli", "__main__", ""), 8),
}


def _module(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    package = parts[-1] == "__init__"
    return ".".join(parts[:-1] if package else parts), package


def import_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Every module of the package -> the modules of the package it imports (anywhere in the file)."""
    files = {_module(p): p for p in (src / "blendsynth").rglob("*.py")}
    modules = {m for m, _ in files}
    graph: dict[str, set[str]] = {}
    for (mod, package), path in files.items():
        here = mod if package else mod.rsplit(".", 1)[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")[: len(here.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                candidates = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                candidates = [a.name for a in node.names]
            else:
                continue
            for name in candidates:
                if not name.startswith("blendsynth"):
                    continue
                while name not in modules and "." in name:
                    name = name.rsplit(".", 1)[0]
                if name in modules and name != mod:
                    found.add(name)
        graph[mod] = found
    return graph


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _host(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[1] == "hosts" else None


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """``a -> b`` for every import of a higher layer, of a host by another host, or of anything but
    ``errors`` by the geometry."""
    found = []
    for mod, targets in sorted(graph.items()):
        for t in sorted(targets):
            a, b = _top(mod), _top(t)
            if a not in LAYER or b not in LAYER:
                found.append(f"{mod} -> {t}: a module with no layer (add it to tests/test_layers.py's LAYER)")
            elif LAYER[b] > LAYER[a] or (a == "geometry" and b not in ("geometry", "errors")):
                found.append(f"{mod} -> {t}")
            elif _host(mod) and _host(t) and _host(mod) != _host(t):
                found.append(f"{mod} -> {t}: a host imports another host")
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _package_parents(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The graph without the edges from a package's ``__init__`` to its own submodules (a package
    re-exporting its modules is not a cycle with them)."""
    return {m: {t for t in ts if not t.startswith(m + ".")} for m, ts in graph.items()}


@pytest.fixture(scope="module")
def package_graph() -> dict[str, set[str]]:
    """The package's import graph, read once for the module's tests (every file parsed)."""
    return import_graph()


def test_every_import_points_down_the_layers_and_no_host_imports_another(package_graph):
    found = upward_imports(package_graph)
    assert not found, "\n".join(found)


def test_no_module_imports_itself_back_through_others(package_graph):
    found = cycles(_package_parents(package_graph))
    assert not found, "\n".join(" <-> ".join(c) for c in found)


def test_every_folder_and_module_of_the_package_has_a_layer():
    tops = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir() if p.suffix == ".py" or (p / "__init__.py").exists()}
    assert tops - {"__init__"} <= set(LAYER), tops - set(LAYER)


def test_the_checks_find_an_upward_import_a_host_pair_and_a_cycle():
    graph = {
        "blendsynth.geometry.a": {"blendsynth.images.b"},
        "blendsynth.images.b": {"blendsynth.geometry.a"},
        "blendsynth.hosts.watch": {"blendsynth.hosts.batch"},
        "blendsynth.hosts.batch": set(),
        "blendsynth.geometry.c": {"blendsynth.errors"},
    }
    assert upward_imports(graph) == [
        "blendsynth.geometry.a -> blendsynth.images.b",
        "blendsynth.hosts.watch -> blendsynth.hosts.batch: a host imports another host",
    ]
    assert cycles(graph) == [["blendsynth.geometry.a", "blendsynth.images.b"]]
