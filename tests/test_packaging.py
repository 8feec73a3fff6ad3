"""Every third-party import is declared in pyproject.toml, and the declarations are true.

The checker walks the source with :mod:`ast` (imports at module level, inside functions,
``sea_pin._optional.import_optional(...)`` calls, and Python code held in strings for
subprocesses) and maps each imported name to the distributions that install it, from the
installed distributions' metadata: ``packages_distributions()`` plus every file of every
distribution, so that wheels that install below a prefix (``pin`` puts ``pinocchio`` under
``cmeel.prefix/lib/python3.X/site-packages``) are found too. The rules:

* what a module imports at module level, or runs in a subprocess, is a base dependency
  (``import sea_pin`` and the command line load every module);
* an import inside a function may also come from an extra, but then only through
  ``import_optional(module, extra, feature=...)``, which names an extra that declares it and
  fails with a one-line ``pip install 'sea_pin[extra]'``;
* imports under ``if TYPE_CHECKING:`` need only be declared somewhere;
* tests and notebooks may use the ``test`` extra, benchmarks the ``bench`` extra.
"""

from __future__ import annotations

import ast
import importlib.metadata
import json
import re
import subprocess
import sys
import tomllib
from collections import defaultdict
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

import sea_pin
from sea_pin.errors import MissingDependencyError, SeaPinError

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PACKAGE = "sea_pin"
HELPER = "import_optional"


def normalise(name: str) -> str:
    """PEP 503 form of a distribution name: ``u_msgpack.Python`` -> ``u-msgpack-python``."""
    return re.sub(r"[-_.]+", "-", name).lower()


# ------------------------------------------------------------------- what is declared
@dataclass(frozen=True)
class Declared:
    """Distributions declared by a pyproject: the base ones and, per extra, the extra's."""

    base: frozenset[str]
    extras: dict[str, frozenset[str]]

    @classmethod
    def from_pyproject(cls, project: dict) -> Declared:
        own = normalise(project["name"])
        raw = {name: list(reqs) for name, reqs in project.get("optional-dependencies", {}).items()}

        def names(reqs: list[str], seen: frozenset[str] = frozenset()) -> frozenset[str]:
            out: set[str] = set()
            for req in reqs:
                m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?", req)
                assert m, f"cannot read the requirement {req!r}"
                if normalise(m.group(1)) == own:  # "sea_pin[dask,pandas]": those extras' names
                    for extra in (e.strip() for e in (m.group(2) or "").split(",") if e.strip()):
                        assert extra in raw, f"{req!r} names an undefined extra {extra!r}"
                        if extra not in seen:
                            out |= names(raw[extra], seen | {extra})
                else:
                    out.add(normalise(m.group(1)))
            return frozenset(out)

        extras = {e: names(r, frozenset({e})) for e, r in raw.items()}
        return cls(names(project.get("dependencies", [])), extras)


# ---------------------------------------------------------------- what provides a name
@cache
def providers() -> dict[str, frozenset[str]]:
    """Top-level import name -> normalised names of the installed distributions providing it."""
    found: dict[str, set[str]] = defaultdict(set)
    for top, dists in importlib.metadata.packages_distributions().items():
        found[top] |= {normalise(d) for d in dists}
    for dist in importlib.metadata.distributions():
        name = normalise(dist.metadata["Name"])
        for file in dist.files or ():
            parts = file.parts
            if "site-packages" in parts:  # installed below a prefix: look past the last one
                parts = parts[len(parts) - parts[::-1].index("site-packages"):]
            if not parts or parts[0] in ("..", "__pycache__") or parts[0].endswith(
                (".dist-info", ".egg-info")
            ):
                continue
            if len(parts) == 1:  # a top-level module file: "six.py", "_cffi_backend.cpython-311-x86_64.so"
                if not parts[0].endswith((".py", ".so", ".pyd")):
                    continue
                found[parts[0].split(".")[0]].add(name)
            else:
                found[parts[0]].add(name)
    return {top: frozenset(dists) for top, dists in found.items()}


# --------------------------------------------------------------------- what is imported
@dataclass(frozen=True)
class Import:
    """One import of a third-party module.

    Attributes:
        module: Dotted module name as written.
        where: ``path:line``.
        kind: "eager" (module level, or code run in a subprocess), "lazy" (inside a
            function), "typing" (under ``if TYPE_CHECKING:``) or "optional" (an
            ``import_optional`` call).
        extra: The extra an "optional" import names.
    """

    module: str
    where: str
    kind: str
    extra: str | None = None

    @property
    def top(self) -> str:
        return self.module.split(".")[0]


class _Collector(ast.NodeVisitor):
    def __init__(self, where: str, local: frozenset[str], *, code_in_strings: bool = True) -> None:
        self.where = where
        self.code_in_strings = code_in_strings
        self.local = local
        self.kinds = ["eager"]
        self.found: list[Import] = []

    def add(self, module: str, node: ast.AST, kind: str | None = None, extra: str | None = None) -> None:
        top = module.split(".")[0]
        if top in sys.stdlib_module_names or top in self.local or top == "__future__":
            return
        where = f"{self.where}:{getattr(node, 'lineno', 0)}"
        self.found.append(Import(module, where, kind or self.kinds[-1], extra))

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self.add(alias.name, node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level == 0 and node.module:
            self.add(node.module, node)

    def _nested(self, node: ast.AST, kind: str) -> None:
        self.kinds.append(kind if self.kinds[-1] == "eager" else self.kinds[-1])
        self.generic_visit(node)
        self.kinds.pop()

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self._nested(node, "lazy")

    def visit_AsyncFunctionDef(self, node: ast.AsyncFunctionDef) -> None:
        self._nested(node, "lazy")

    def visit_Lambda(self, node: ast.Lambda) -> None:
        self._nested(node, "lazy")

    def visit_If(self, node: ast.If) -> None:
        test = node.test
        if (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
            isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
        ):
            self.kinds.append("typing")
            for child in node.body:
                self.visit(child)
            self.kinds.pop()
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        name = getattr(func, "id", None) or getattr(func, "attr", None)
        if name == HELPER:
            args = [a.value if isinstance(a, ast.Constant) else None for a in node.args[:2]]
            kw = {k.arg: k.value.value for k in node.keywords if isinstance(k.value, ast.Constant)}
            module, extra = (args + [None, None])[:2]
            module, extra = kw.get("module", module), kw.get("extra", extra)
            if not isinstance(module, str) or not isinstance(extra, str):
                self.found.append(Import("<not a literal>", f"{self.where}:{node.lineno}", "optional", None))
            else:
                self.add(module, node, "optional", extra)
        self.generic_visit(node)

    def visit_Constant(self, node: ast.Constant) -> None:
        # Python code in a string, run in a subprocess (``python -c CODE``): its imports run
        # whenever that code does, so they count as module-level imports.
        if self.code_in_strings and isinstance(node.value, str) and "import " in node.value:
            try:
                tree = ast.parse(node.value)
            except SyntaxError:
                return
            inner = _Collector(f"{self.where} (code in a string from line {node.lineno})", self.local)
            inner.visit(tree)
            self.found += inner.found


def _notebook_code(path: Path) -> str:
    from IPython.core.inputtransformer2 import TransformerManager  # magics -> plain Python

    cells = json.loads(path.read_text())["cells"]
    transform = TransformerManager().transform_cell
    return "\n".join(transform("".join(c["source"])) for c in cells if c["cell_type"] == "code")


def collect_imports(
    root: Path, local: frozenset[str] = frozenset({PACKAGE}), *, code_in_strings: bool = True
) -> list[Import]:
    """Third-party imports of every .py file (and notebook) below ``root``.

    Args:
        root: Folder to walk.
        local: Top-level names that are not third-party (the package itself, test helpers).
        code_in_strings: Whether Python code held in strings (for subprocesses) counts.
    """
    found: list[Import] = []
    for path in sorted(root.rglob("*")):
        if path.suffix not in (".py", ".ipynb") or ".ipynb_checkpoints" in path.parts:
            continue
        code = _notebook_code(path) if path.suffix == ".ipynb" else path.read_text()
        where = str(path.relative_to(root.parent))
        collector = _Collector(where, local, code_in_strings=code_in_strings)
        collector.visit(ast.parse(code, filename=where))
        found += collector.found
    return found


# ------------------------------------------------------------------------ the rules
def check_source(imports: list[Import], declared: Declared) -> list[str]:
    """Problems of the library's imports: one line each, naming the import and the fix."""
    problems = []
    all_extras = frozenset().union(*declared.extras.values())
    for imp in imports:
        dists = providers().get(imp.top, frozenset())
        label = f"{imp.where}: {imp.module!r}"
        if imp.module == "<not a literal>":
            problems.append(f"{label}: {HELPER}() needs literal module and extra names")
        elif not dists:
            problems.append(f"{label} is provided by no installed distribution; install it and declare it")
        elif imp.kind == "optional":
            extra_dists = declared.extras.get(imp.extra or "")
            if extra_dists is None:
                problems.append(f"{label}: {HELPER}() names extra {imp.extra!r}, which pyproject.toml "
                                f"does not define ({sorted(declared.extras)})")
            elif not dists & extra_dists:
                problems.append(f"{label}: extra {imp.extra!r} does not declare {sorted(dists)}")
        elif imp.kind == "typing":
            if not dists & (declared.base | all_extras):
                problems.append(f"{label}: declare {sorted(dists)} in pyproject.toml")
        elif dists & declared.base:
            continue
        elif dists & all_extras:
            extras = sorted(e for e, d in declared.extras.items() if d & dists)
            where = "at module level" if imp.kind == "eager" else "directly"
            problems.append(f"{label} is only in extra {extras} but imported {where}; import it inside "
                            f"the function that needs it with {HELPER}({imp.module!r}, {extras[0]!r}, ...)")
        else:
            problems.append(f"{label} needs {sorted(dists)} in [project] dependencies of pyproject.toml")
    return problems


def check_support(imports: list[Import], allowed: frozenset[str]) -> list[str]:
    """Problems of the tests', notebooks' or benchmarks' imports against ``allowed``.

    ``import_optional`` calls are left out: here they test the helper, not a dependency.
    """
    problems = []
    for imp in (i for i in imports if i.kind != "optional"):
        dists = providers().get(imp.top, frozenset())
        if not dists & allowed:
            need = sorted(dists) or "(not installed)"
            problems.append(f"{imp.where}: {imp.module!r} needs {need} declared")
    return problems


DECLARED = Declared.from_pyproject(PYPROJECT["project"])


# ------------------------------------------------------------------------- the tests
def test_every_import_of_the_library_is_declared():
    imports = collect_imports(ROOT / "src" / PACKAGE)
    assert {"numpy", "pinocchio", "tomli_w", "umsgpack", "tornado"} <= {i.top for i in imports}
    assert check_source(imports, DECLARED) == []


def test_wheels_below_a_prefix_are_mapped_from_their_files():
    assert "pin" in providers()["pinocchio"]
    assert "example-robot-data-loaders" in providers()["example_robot_data"]
    assert "u-msgpack-python" in providers()["umsgpack"]


@pytest.mark.parametrize(("root", "extras"), [("tests", ("test",)), ("notebooks", ("test",)),
                                             ("notebooks", ("docs",)), ("benchmarks", ("bench",))])
def test_tests_notebooks_and_benchmarks_declare_what_they_import(root, extras):
    allowed = DECLARED.base.union(*(DECLARED.extras[e] for e in extras))
    local = frozenset({PACKAGE} | {p.stem for p in (ROOT / root).rglob("*.py")})
    # tests hold planted code in strings (below): only their own imports count
    imports = collect_imports(ROOT / root, local, code_in_strings=False)
    assert imports
    assert check_support(imports, allowed) == []


PLANTED = '''
"""A module with every kind of import the checker must judge."""
import numpy                      # base: fine
import yaml                       # installed (PyYAML, through dask) but declared nowhere
import sea_pin_no_such_module     # installed by nothing

SERVER = """
import psutil
print(psutil.cpu_count())
"""                               # code for a subprocess: psutil is only a test extra


def to_toml(d):
    import tomli_w                # lazy, base: fine
    import dask                   # lazy, but extra-only and not through the helper
    return tomli_w.dumps(d)


def client():
    dd = import_optional("dask.distributed", "dask", feature="--scheduler")  # fine
    df = import_optional("dask.dataframe", "pandas", feature="x")         # wrong extra
    return import_optional("dask.bag", "nosuchextra", feature="y"), dd, df  # undefined extra
'''


def test_the_checker_reports_planted_undeclared_imports(tmp_path):
    pkg = tmp_path / "planted"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(PLANTED)
    problems = check_source(collect_imports(pkg, frozenset({"planted"})), DECLARED)
    reported = sorted(re.search(r": '([\w.]+)'", p).group(1) for p in problems)
    expected = ["dask", "dask.bag", "dask.dataframe", "psutil", "sea_pin_no_such_module", "yaml"]
    assert reported == expected, problems
    text = "\n".join(problems)
    assert "planted/__init__.py:4: 'yaml' needs ['pyyaml'] in [project] dependencies" in text
    assert "import it inside the function that needs it with import_optional('dask', 'dask', ...)" in text
    assert "code in a string from line 7" in text


def test_the_checker_catches_the_defects_of_issue_10():
    """Without tomli-w and u-msgpack-python declared, the real source fails the check."""
    base = DECLARED.base - {"tomli-w", "u-msgpack-python", "tornado"}
    problems = check_source(collect_imports(ROOT / "src" / PACKAGE), Declared(base, DECLARED.extras))
    assert any("studies/experiment.py" in p and "'tomli_w' needs ['tomli-w']" in p for p in problems)
    assert any("views/meshcat/page.py" in p and "'umsgpack' needs ['u-msgpack-python']" in p
               for p in problems)
    assert any("views/meshcat/server.py" in p and "'tornado.web' needs ['tornado']" in p for p in problems)


#: Library calls that load an optional package, and the extra that provides it.
OPTIONAL_CALLS = {".to_dataframe(": "pandas", "--scheduler": "dask"}


@pytest.mark.parametrize("extra", ["test", "docs"])
def test_the_extras_that_run_the_notebooks_hold_what_their_calls_load(extra):
    """The docs build executes every notebook with only the docs extra installed (CI runs it
    before the test extra): a notebook calling ``to_dataframe()`` needs pandas there (it did not)."""
    text = "".join(p.read_text() for p in sorted((ROOT / "notebooks").glob("*.ipynb")))
    needed = {optional for call, optional in OPTIONAL_CALLS.items() if call in text}
    assert "pandas" in needed  # notebooks 02 and 07 tabulate results
    for optional in needed:
        assert DECLARED.extras[optional] <= DECLARED.extras[extra], (extra, optional)


def test_self_referencing_extras_are_resolved():
    declared = Declared.from_pyproject(
        {"name": "sea_pin", "dependencies": ["numpy>=2"],
         "optional-dependencies": {"a": ["Foo_Bar[x]>=1"], "b": ["sea_pin[a]", "baz"]}}
    )
    assert declared.base == {"numpy"}
    assert declared.extras == {"a": {"foo-bar"}, "b": {"foo-bar", "baz"}}


def test_import_sea_pin_and_the_cli_load_no_optional_package():
    # the library's optional parts; the test and docs extras are tooling (meshcat itself imports
    # IPython when it is installed, which the docs extra installs for the notebooks)
    tooling = ("test", "docs")
    optional = frozenset().union(*(d for e, d in DECLARED.extras.items() if e not in tooling)) - DECLARED.base
    assert {"dask", "pandas"} <= optional
    code = (
        "import sys, importlib, sea_pin, sea_pin.cli\n"
        "for module, _ in sea_pin.cli.COMMANDS.values(): importlib.import_module('sea_pin.cli.' + module)\n"
        "print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    leaked = sorted(top for top in out.split() if providers().get(top, frozenset()) & optional)
    assert leaked == []


# -------------------------------------------------------------- the declarations' truth
def test_requires_python_is_true_and_agrees_with_the_tools():
    assert PYPROJECT["project"]["requires-python"] == ">=3.11"  # tomllib
    assert PYPROJECT["tool"]["ruff"]["target-version"] == "py311"
    assert PYPROJECT["tool"]["mypy"]["python_version"] == "3.11"
    for path in (ROOT / "src" / PACKAGE).rglob("*.py"):  # no syntax newer than 3.11
        ast.parse(path.read_text(), filename=str(path), feature_version=(3, 11))


def test_version_is_declared_once_in_effect():
    assert sea_pin.__version__ == PYPROJECT["project"]["version"]
    out = subprocess.run([sys.executable, "-m", "sea_pin.cli", "--version"], capture_output=True,
                         text=True, check=True).stdout
    assert out == f"sea-pin {PYPROJECT['project']['version']}\n"


def test_import_optional_names_the_extra_in_one_line():
    from sea_pin._optional import import_optional

    assert import_optional("json", "none", feature="x") is json
    with pytest.raises(MissingDependencyError) as info:
        import_optional("sea_pin_no_such_module.sub", "dask", feature="sweep --scheduler")
    message = str(info.value)
    assert "\n" not in message
    assert message == ("sweep --scheduler needs the optional module 'sea_pin_no_such_module.sub', which "
                       "cannot be imported (No module named 'sea_pin_no_such_module'); install it with: "
                       "pip install 'sea_pin[dask]'")
    assert isinstance(info.value, SeaPinError) and isinstance(info.value, ImportError)


def test_sweep_scheduler_without_dask_is_a_one_line_error(tmp_path):
    # dask made unimportable in a child process: the CLI says which extra to install
    code = (
        "import sys; sys.modules['dask'] = None\n"
        "from sea_pin.cli import main\n"
        f"sys.exit(main(['sweep', '--k1', '100:200:2', '--k2', '100:200:2', '--duration', '0.1',"
        f" '--scheduler', 'tcp://127.0.0.1:1', '--out', {str(tmp_path / 'out')!r}]))\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith("sea-pin: error: sweep --scheduler needs the optional module "
                                 "'dask.distributed', which cannot be imported (")
    assert res.stderr.endswith("); install it with: pip install 'sea_pin[dask]'\n")
    assert res.stderr.count("\n") == 1
