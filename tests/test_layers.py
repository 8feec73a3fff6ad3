"""The package's layers: no module imports a higher layer, and no two files import each other.

Every import of every module of ``src/sea_pin`` is read with :mod:`ast`: module-level ones,
imports inside functions (lazy), imports under ``if TYPE_CHECKING:`` and ``importlib`` calls
with a constant module name. The layers, lowest first (docs/architecture.md)::

    helpers (errors, _validation, _io, _jit, budget, ...) < dynamics < laws < engine < studies
        < io < views < cli

with ``sea_pin/__init__.py`` the facade above them all, imported by nothing inside the package.
The one allowed exception: a result's ``plot()`` method may import ``views`` lazily (a notebook
convenience), and such an import is left out of the search for circles too.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "sea_pin"

#: Layer of each subpackage (and of the ``io`` module); top-level modules are helpers (0).
LAYERS = {"dynamics": 1, "laws": 2, "engine": 3, "studies": 4, "io": 5, "views": 6, "cli": 7}
NAMES = {0: "helpers", **{v: k for k, v in LAYERS.items()}, 8: "facade"}
FACADE = "sea_pin"


@dataclass(frozen=True)
class Import:
    """One import statement: who imports what, where, and whether it is a plot() convenience."""

    source: str
    target: str
    line: int
    in_plot: bool


def module_name(path: Path, root: Path = SRC) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(root: Path = SRC) -> dict[str, Path]:
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def layer(name: str) -> int:
    if name == FACADE:
        return 8
    parts = name.split(".")
    return LAYERS.get(parts[1], 0)


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    """The longest prefix of a dotted name that is a module of the package."""
    while name:
        if name in known:
            return name
        name = name.rpartition(".")[0]
    return None


def imports(known: dict[str, Path]) -> list[Import]:
    """Every import of a sea_pin module by a sea_pin module."""
    return [imp for name, path in known.items() for imp in _imports_of(name, path, known)]


def _stem(node: ast.ImportFrom, package: str) -> str:
    """The absolute name of the module a ``from ... import`` reads (relative to ``package``)."""
    if not node.level:
        return node.module or ""
    parts = package.split(".")
    return ".".join(parts[: len(parts) - (node.level - 1)] + ([node.module] if node.module else []))


def _targets(node: ast.AST, package: str, known: dict[str, Path]) -> list[str]:
    """The sea_pin modules one AST node imports (none for a node that is not an import)."""
    if isinstance(node, ast.ImportFrom):
        stem = _stem(node, package)
        if stem != FACADE and not stem.startswith(FACADE + "."):
            return []
        return [f"{stem}.{a.name}" if f"{stem}.{a.name}" in known else stem for a in node.names]
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == FACADE]
    func = getattr(node, "func", None)
    if isinstance(node, ast.Call) and getattr(func, "attr", getattr(func, "id", "")) == "import_module":
        arg = node.args[0] if node.args else None
        if isinstance(arg, ast.JoinedStr) and arg.values:
            arg = arg.values[0]  # the constant head of an f-string
        text = arg.value if isinstance(arg, ast.Constant) else ""
        if isinstance(text, str) and text.startswith(FACADE + "."):
            return [text.rstrip(".")]
    return []


def _imports_of(name: str, path: Path, known: dict[str, Path]) -> list[Import]:
    found: list[Import] = []
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]

    def visit(node: ast.AST, in_plot: bool, in_class: bool) -> None:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            in_plot = in_plot or (in_class and node.name == "plot")
        for target in _targets(node, package, known):
            resolved = _resolve(target, known)
            if resolved is not None and resolved != name:
                found.append(Import(name, resolved, getattr(node, "lineno", 0), in_plot))
        for child in ast.iter_child_nodes(node):
            visit(child, in_plot, isinstance(node, ast.ClassDef))

    visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)), False, False)
    return found


def violations(known: dict[str, Path]) -> list[str]:
    """Imports of a higher layer (or of the facade), except a plot() method's lazy ``views`` import."""
    out = []
    for imp in imports(known):
        src, dst = layer(imp.source), layer(imp.target)
        if imp.source == FACADE:
            continue
        if dst == 8 or dst > src and not (imp.in_plot and dst == LAYERS["views"]):
            out.append(f"{imp.source}:{imp.line} ({NAMES[src]}) imports {imp.target} ({NAMES[dst]})")
    return out


def circles(known: dict[str, Path]) -> list[list[str]]:
    """Groups of files that import each other (strongly connected components of two or more)."""
    graph: dict[str, set[str]] = {m: set() for m in known}
    for imp in imports(known):
        if not (imp.in_plot and layer(imp.target) == LAYERS["views"]):
            graph[imp.source].add(imp.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def connect(v: str) -> None:  # Tarjan
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    return groups


def test_the_walk_sees_every_kind_of_import(tmp_path: Path) -> None:
    """The checker itself, on a made-up package: each kind of bad import is found, the exception is not."""
    pkg = tmp_path / "sea_pin"
    files = {
        "__init__.py": "from .engine.run import go\n",
        "_help.py": "X = 1\n",
        "dynamics/__init__.py": "",
        "dynamics/a.py": "def f():\n    from ..laws.b import g\n",  # lazy, upward, and a circle
        "laws/__init__.py": "",
        "laws/b.py": "from typing import TYPE_CHECKING\nfrom ..dynamics import a\n"
                     "if TYPE_CHECKING:\n    from ..studies.s import S\n",  # upward under TYPE_CHECKING
        "engine/__init__.py": "",
        "engine/run.py": "import importlib\nclass R:\n    def plot(self):\n        from ..views import v\n"
                         "    def save(self):\n        from ..views import v\n"
                         "def law(n):\n    return importlib.import_module(f'sea_pin.studies.{n}')\n",
        "studies/__init__.py": "",
        "studies/s.py": "from .. import _help\n",
        "studies/t.py": "def f():\n    from .views import v\n",  # one level too few: no such module
        "views/__init__.py": "",
        "views/v.py": "from .. import go\n",  # the facade
    }
    for rel, text in files.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
    known = modules(pkg)
    found = "\n".join(violations(known))
    assert "sea_pin.dynamics.a:2 (dynamics) imports sea_pin.laws.b (laws)" in found
    assert "sea_pin.laws.b:4 (laws) imports sea_pin.studies.s (studies)" in found
    assert "sea_pin.engine.run:6 (engine) imports sea_pin.views.v (views)" in found  # save(), not plot()
    assert "engine.run:4" not in found  # plot() may
    assert "sea_pin.engine.run:8 (engine) imports sea_pin.studies (studies)" in found
    assert "sea_pin.views.v:1 (views) imports sea_pin (facade)" in found
    assert len(found.splitlines()) == 5
    assert unresolved(known) == ["sea_pin.studies.t:2 imports sea_pin.studies.views, which does not exist"]
    # the facade -> engine.run -> (save(), not plot()) views.v -> facade loop is a circle too
    assert sorted(circles(known)) == [["sea_pin", "sea_pin.engine.run", "sea_pin.views.v"],
                                      ["sea_pin.dynamics.a", "sea_pin.laws.b"]]


def test_the_walk_reads_the_whole_package() -> None:
    known = modules()
    assert len(known) > 50
    found = imports(known)
    # a sample of the real imports at each depth: module level, lazy, TYPE_CHECKING
    pairs = {(i.source, i.target) for i in found}
    assert ("sea_pin.engine.loop", "sea_pin.dynamics.plant") in pairs
    assert ("sea_pin.engine.results", "sea_pin.views.plotting") in pairs  # RunResult.plot
    assert any(i.in_plot for i in found)


def unresolved(known: dict[str, Path]) -> list[str]:
    """sea_pin imports of a module that does not exist (a relative import with a level too few)."""
    out = []
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                stems = [_stem(node, package)]
            elif isinstance(node, ast.Import):
                stems = [a.name for a in node.names]
            else:
                continue
            out += [f"{name}:{node.lineno} imports {s}, which does not exist" for s in stems
                    if s.split(".")[0] == FACADE and s not in known]
    return out


def test_every_import_names_a_module_that_exists() -> None:
    bad = unresolved(modules())
    assert not bad, "\n".join(bad)


def test_no_module_imports_a_higher_layer() -> None:
    bad = violations(modules())
    assert not bad, "imports of a higher layer:\n" + "\n".join(bad)


def test_no_files_import_each_other() -> None:
    groups = circles(modules())
    assert not groups, "files that import each other: " + "; ".join(" <-> ".join(g) for g in groups)


@pytest.mark.parametrize("package", sorted(LAYERS))
def test_every_layer_exists(package: str) -> None:
    assert (SRC / package).is_dir() or (SRC / f"{package}.py").is_file()
