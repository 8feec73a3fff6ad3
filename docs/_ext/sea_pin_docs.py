"""Sphinx extension that keeps the sea_pin site in step with the code, the notebooks and the CLI.

At ``config-inited`` (before Sphinx looks for sources, autosummary and myst-nb run) it

* writes ``docs/api/index.rst``: an autosummary of every name of ``sea_pin.__all__`` (one page
  each, documented as ``sea_pin.NAME``) and of every public module under ``src/sea_pin/``
  (found on disk, so new modules and subpackages appear by themselves; ``sea_pin.cli`` is
  left to the CLI page);
* keeps the jupyter-cache honest: it is wiped when the library's source changed since the
  cached runs (jupyter-cache keys on the notebook alone) or when a file that an earlier run
  wrote beside the notebooks (``notebooks/output/...``) has gone;
* runs ``sea-pin reproduce --quick`` into ``docs/_build/reproduce`` unless a run of the same
  library source is there, and writes the snippet that embeds its meshcat pages;
* renders the parameter-file reference with ``sea_pin.dynamics.schema.render_reference()``
  when that function exists, and a placeholder page otherwise.

At ``build-finished`` it copies the meshcat pages that the built pages point to (the
reproduction's, and those the notebooks wrote into ``notebooks/output/``) into the HTML tree,
checks that every local ``src``/``href`` of every built page resolves, and checks that every
name of ``sea_pin.__all__`` is documented. Failures are Sphinx warnings, so ``-W`` fails the
build on them.

A ``missing-reference`` handler resolves a Python reference that Sphinx missed to the object
the name denotes in Python: looked up in the docstring's class, then in the module that defines
the documented object (for a re-exported object documented as ``sea_pin.NAME`` that is not
``sea_pin``: ``:data:`DIVERGENCE_BOUND``` in ``FlexibleJointPlant.advance``), then among the
names of ``__all__``; the object found is linked where it is documented. A reference that
denotes nothing is still reported. Two ``autodoc-process-docstring`` hooks let
reStructuredText read the plain-text docstrings as written (``|x|``, and napoleon's
``type: description`` reading of attribute docstrings), and the CLI page is re-read at every
build, since Sphinx cannot see that it depends on the parser's code.
"""

from __future__ import annotations

import copy
import hashlib
import html
import importlib
import inspect
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlsplit

from docutils import nodes
from sphinx import addnodes
from sphinx.application import Sphinx
from sphinx.util import logging

import sea_pin

logger = logging.getLogger(__name__)

DOCS = Path(__file__).resolve().parents[1]
ROOT = DOCS.parent
BUILD = DOCS / "_build"
GENERATED = BUILD / "generated"
REPRODUCE = BUILD / "reproduce"
JUPYTER_CACHE = BUILD / ".jupyter_cache"
API_DIR = DOCS / "api"
NOTEBOOKS = DOCS / "notebooks"  # a symlink to ../notebooks: they run where they live
PACKAGE = Path(sea_pin.__file__).resolve().parent

#: Sub-packages left out of the API pages (the CLI page documents the command line).
API_EXCLUDED = ("sea_pin.cli",)
#: The command that makes the Reproduction page's report, figures and animation.
REPRODUCE_ARGS = ("reproduce", "--quick")


# --------------------------------------------------------------------------- helpers
def write_if_changed(path: Path, text: str) -> None:
    """Write ``text`` unless the file already holds it (keeps incremental builds incremental)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def source_stamp() -> str:
    """Hash of the sea_pin source the build runs (package files and the bundled URDFs)."""
    digest = hashlib.sha256()
    roots = [PACKAGE] + ([ROOT / "urdf"] if (ROOT / "urdf").is_dir() else [])
    for root in roots:
        for path in sorted(root.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                digest.update(str(path.relative_to(root)).encode())
                digest.update(path.read_bytes())
    return digest.hexdigest()


# ------------------------------------------------------------------------ API pages
def public_modules() -> dict[str, list[str]]:
    """Public modules under the package directory, grouped by sub-package.

    Read from the file system rather than ``pkgutil``, which skips namespace packages (the
    sub-packages have no ``__init__.py`` today).
    """
    groups: dict[str, list[str]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if not parts or any(p.startswith("_") for p in parts):
            continue  # the package itself (the API index) and private modules
        name = ".".join(["sea_pin", *parts])
        if any(name == ex or name.startswith(ex + ".") for ex in API_EXCLUDED):
            continue
        group = ".".join(["sea_pin", *parts[:-1]]) if len(parts) > 1 else "sea_pin"
        groups.setdefault(group, []).append(name)
    return groups


def exported_by_module() -> dict[str, list[str]]:
    """``{defining module: [names of sea_pin.__all__ defined there]}``."""
    out: dict[str, list[str]] = {}
    for name in sea_pin.__all__:
        module = getattr(getattr(sea_pin, name), "__module__", None)
        if module:
            out.setdefault(module, []).append(name)
    return out


def _kind(obj: Any) -> str:
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return "Exceptions"
    if inspect.isclass(obj):
        return "Classes"
    if callable(obj):
        return "Functions"
    return "Data"


def api_index() -> str:
    """The text of ``api/index.rst``."""
    lines = [
        ".. This file is generated by docs/_ext/sea_pin_docs.py at every build: do not edit.",
        "",
        "API reference",
        "=============",
        "",
        "Everything ``sea_pin.__all__`` exports is importable from the top-level package",
        "(``from sea_pin import shape_robot``) and documented under that name; the modules below",
        "hold the rest, including the optional viewers (``sea_pin.views``) that",
        "``import sea_pin`` does not load.",
        "",
    ]
    groups: dict[str, list[str]] = {}
    for name in sorted(sea_pin.__all__):
        groups.setdefault(_kind(getattr(sea_pin, name)), []).append(name)
    for kind in ("Classes", "Functions", "Exceptions", "Data"):
        if kind not in groups:
            continue
        lines += [kind, "-" * len(kind), "", ".. autosummary::", "   :toctree: generated", ""]
        lines += [f"   ~sea_pin.{name}" for name in groups[kind]] + [""]
    lines += ["Modules", "-------", ""]
    for group, modules in public_modules().items():
        lines += [f"``{group}``", "~" * (len(group) + 4), "", ".. autosummary::",
                  "   :toctree: generated", ""]
        lines += [f"   {m}" for m in modules] + [""]
    # last: the module directive makes sea_pin the current module of what follows it
    lines += ["The ``sea_pin`` package", "-----------------------", "", ".. automodule:: sea_pin", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------- notebooks
def prepare_notebook_cache() -> None:
    """Wipe the jupyter-cache when its runs no longer describe what a run would give now.

    ``jupyter_cache_stamp.json`` records the library source of the cached runs and the files
    that the notebooks had written beside themselves after the last successful build.
    """
    stamp_file = BUILD / "jupyter_cache_stamp.json"
    stamp = source_stamp()
    try:
        recorded = json.loads(stamp_file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        recorded = {}
    side_files = recorded.get("side_files", [])
    missing = [f for f in side_files if not (NOTEBOOKS / f).is_file()]
    if recorded.get("source") != stamp or missing:
        if JUPYTER_CACHE.exists():
            why = ("the sea_pin source changed" if recorded.get("source") != stamp
                   else f"files written by the notebooks are gone ({', '.join(missing[:3])})")
            logger.info(f"sea_pin_docs: clearing the notebook cache: {why}")
            shutil.rmtree(JUPYTER_CACHE)
        side_files = []
    BUILD.mkdir(parents=True, exist_ok=True)
    stamp_file.write_text(json.dumps({"source": stamp, "side_files": side_files}), encoding="utf-8")


def notebook_side_files() -> list[str]:
    """Files beside the notebooks that are neither notebooks nor checkpoints (their outputs)."""
    out = []
    for path in sorted(NOTEBOOKS.rglob("*")):
        rel = path.relative_to(NOTEBOOKS)
        if path.is_file() and path.suffix != ".ipynb" and not any(
                p.startswith(".") or p == "__pycache__" for p in rel.parts):
            out.append(rel.as_posix())
    return out


def record_notebook_side_files() -> None:
    """Note what the notebooks wrote beside themselves, for :func:`prepare_notebook_cache`."""
    stamp_file = BUILD / "jupyter_cache_stamp.json"
    data = json.loads(stamp_file.read_text(encoding="utf-8"))
    data["side_files"] = notebook_side_files()
    stamp_file.write_text(json.dumps(data), encoding="utf-8")


# ---------------------------------------------------------------------- reproduction
def run_reproduction() -> None:
    """``sea-pin reproduce --quick`` into docs/_build/reproduce, once per library source."""
    stamp = source_stamp() + " ".join(REPRODUCE_ARGS)
    stamp_file = REPRODUCE / "docs_stamp.txt"
    if not (stamp_file.is_file() and stamp_file.read_text(encoding="utf-8") == stamp):
        BUILD.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix="reproduce-", dir=BUILD))
        logger.info(f"sea_pin_docs: running sea-pin {' '.join(REPRODUCE_ARGS)} (about 20 s)")
        env = dict(os.environ, MPLBACKEND="Agg")
        proc = subprocess.run([sys.executable, "-m", "sea_pin.cli", *REPRODUCE_ARGS, "--out", str(tmp)],
                              env=env, capture_output=True, text=True, check=False)
        if not (tmp / "report.md").is_file():
            shutil.rmtree(tmp, ignore_errors=True)
            raise RuntimeError(f"sea-pin reproduce wrote no report (exit code {proc.returncode}):\n"
                               f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
        if proc.returncode != 0:
            problems = [line for line in proc.stdout.splitlines() if line.startswith("problem:")]
            logger.warning(f"sea-pin reproduce exited with {proc.returncode}: {'; '.join(problems)}",
                           type="sea_pin", subtype="reproduce")
        (tmp / "docs_stamp.txt").write_text(stamp, encoding="utf-8")
        if REPRODUCE.exists():
            shutil.rmtree(REPRODUCE)
        tmp.rename(REPRODUCE)
    pages = sorted(p.name for p in REPRODUCE.glob("*.html"))
    lines = [f"<!-- generated by docs/_ext/sea_pin_docs.py from {REPRODUCE.relative_to(DOCS)} -->", ""]
    for name in pages:
        lines += [
            f"### `{name}`",
            "",
            "Drag the time slider under *Open Controls → Animations* to scrub the robot: links",
            "solid, motors as a translucent ghost, the desired end-effector path as a line.",
            f'<a href="reproduce/{html.escape(name)}">Open the page on its own</a>.',
            "",
            f'<iframe class="sea-pin-meshcat" src="reproduce/{html.escape(name)}" '
            f'title="meshcat animation {html.escape(name)}"></iframe>',
            "",
        ]
    if not pages:
        lines += ["This run of `sea-pin reproduce` wrote no animation.", ""]
    write_if_changed(GENERATED / "reproduce_animations.md", "\n".join(lines))


# ------------------------------------------------------------ parameter-file reference
PARAMETER_PLACEHOLDER = """\
# Parameter file reference

This version of sea_pin has no parameter-file schema yet
(`sea_pin.dynamics.schema.render_reference()`), so this page is a placeholder: the
bundled files in `urdf/` (for instance `urdf/paper_sim.toml`) and
{class}`sea_pin.SeaParameters` describe the parameters meanwhile. The page is rendered from
the schema at every build once the schema module exists.
"""


def render_parameter_reference() -> None:
    """``sea_pin.dynamics.schema.render_reference()`` (Markdown) if it exists, else a placeholder."""
    try:
        schema = importlib.import_module("sea_pin.dynamics.schema")
    except ModuleNotFoundError as exc:
        if exc.name not in ("sea_pin.dynamics.schema", "sea_pin.dynamics"):
            raise  # the schema exists but imports something missing: a real error
        schema = None
    render = getattr(schema, "render_reference", None)
    if render is None:
        text = PARAMETER_PLACEHOLDER
    else:
        text = str(render()).strip() + "\n"
        if not text.startswith("# "):
            text = "# Parameter file reference\n\n" + text
    write_if_changed(GENERATED / "parameters.md", text)


# ---------------------------------------------------------------- docstring reading
#: Inline markup that keeps its ``|`` characters: literals, roles, interpreted text.
_PROTECTED = re.compile(r"``.+?``|:[\w:.+-]+:`[^`]*`|`[^`]*`_{0,2}")
_UNESCAPED_BAR = re.compile(r"(?<!\\)\|")


def _escape_bars(line: str) -> str:
    out, pos = [], 0
    for match in _PROTECTED.finditer(line):
        out += [_UNESCAPED_BAR.sub(r"\\|", line[pos:match.start()]), match.group()]
        pos = match.end()
    out.append(_UNESCAPED_BAR.sub(r"\\|", line[pos:]))
    return "".join(out)


def _looks_like_type(text: str) -> bool:
    """Whether ``text`` reads as a type expression ("float", "tuple[int, int] | None")."""
    flat = re.sub(r"\[.*\]", "", text.strip())
    flat = re.sub(r"\s+(\||or)\s+", "|", flat)
    return bool(flat) and not re.search(r"\s", flat) and not re.search(r"[()=@]", flat)


def read_plain_docstring(app: Sphinx, what: str, name: str, obj: Any, options: Any,
                         lines: list[str]) -> None:
    """Before napoleon: escape the ``|`` of ``|x|``, which reStructuredText reads as a substitution.

    sea_pin's docstrings write absolute values and norms as ``|x|``. Bars inside literals,
    roles, ``::`` blocks (``.. math::`` too) and doctest lines are left alone.
    """
    block_indent: int | None = None
    for i, line in enumerate(lines):
        indent = len(line) - len(line.lstrip())
        if block_indent is not None:
            if not line.strip() or indent > block_indent:
                continue
            block_indent = None
        if line.rstrip().endswith("::"):
            block_indent = indent
        if line.lstrip().startswith((">>>", "... ")):
            continue
        lines[i] = _escape_bars(line)


def _alias_types(text: str, aliases: dict[str, str]) -> str:
    for alias, target in aliases.items():
        text = re.sub(rf"(?<![\w.]){re.escape(alias)}(?![\w.])", target, text)
    return text


def tidy_napoleon_output(app: Sphinx, what: str, name: str, obj: Any, options: Any,
                         lines: list[str]) -> None:
    """After napoleon: undo its misreadings of plain-text attribute docstrings.

    * Napoleon reads the first line of an attribute's docstring as ``type: description`` when
      it has a colon. Where the text before the colon is no type ("Resolution of saved
      figures [dots per inch]: modest, ..."), the line is put back together.
    * Types it takes from annotations (dataclass fields) keep the alias names of the source
      (``FloatArray``); they are spelled as ``autodoc_type_aliases`` spells them in signatures.
    """
    if what in ("attribute", "data", "property"):
        typed = [i for i, line in enumerate(lines) if line.startswith(":type: ")]
        if typed and typed[-1] == len(lines) - 1:
            head = lines[-1][len(":type: "):]
            if not _looks_like_type(head):
                del lines[-1]
                while lines and not lines[-1].strip():
                    del lines[-1]
                first = next((i for i, line in enumerate(lines) if line.strip()), None)
                if first is None:
                    lines.append(head)
                else:
                    lines[first] = f"{head}: {lines[first]}"
    aliases = app.config.autodoc_type_aliases
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        if stripped.startswith((":type ", ":type:", ":vartype ", ":rtype:")):
            lines[i] = _alias_types(line, aliases)


# --------------------------------------------------------------------------- events
def config_inited(app: Sphinx, config: Any) -> None:
    """Write the generated sources before Sphinx looks for sources."""
    write_if_changed(API_DIR / "index.rst", api_index())
    prepare_notebook_cache()
    run_reproduction()
    render_parameter_reference()


class _LocalLinks(HTMLParser):
    """Collects the local ``src``/``href`` targets of one page (not those inside ``srcdoc``)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.targets: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for key, value in attrs:
            if key in ("src", "href") and value:
                parts = urlsplit(value)
                if not parts.scheme and not parts.netloc and parts.path:
                    self.targets.append(unquote(parts.path))


def copy_and_check_links(app: Sphinx) -> None:
    """Copy referenced side files into the HTML tree and report local links that resolve nowhere."""
    out = Path(app.outdir)
    if REPRODUCE.is_dir():
        for page in REPRODUCE.glob("*.html"):
            (out / "reproduce").mkdir(exist_ok=True)
            shutil.copy2(page, out / "reproduce" / page.name)
    src = Path(app.srcdir)
    broken = []
    for page in sorted(out.rglob("*.html")):
        rel_dir = page.parent.relative_to(out)
        if rel_dir.parts[:1] in (("_static",), ("reproduce",), ("_sources",)):
            continue  # pages of others (meshcat, MathJax), not built by Sphinx
        parser = _LocalLinks()
        parser.feed(page.read_text(encoding="utf-8", errors="replace"))
        for target in parser.targets:
            if target.startswith("/"):
                broken.append(f"{page.relative_to(out)}: absolute link {target}")
                continue
            built = (page.parent / target).resolve()
            if built.exists():
                continue
            # a file a notebook wrote beside itself: copy it to the same place in the tree
            beside_source = (src / rel_dir / target).resolve()
            if beside_source.is_file() and (src / rel_dir).resolve() in beside_source.parents:
                built.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(beside_source, built)
            else:
                broken.append(f"{page.relative_to(out)}: {target}")
    for item in broken:
        logger.warning(f"broken local link in the built site: {item}", type="sea_pin", subtype="link")


def check_public_api(app: Sphinx) -> None:
    """Warn about names of ``sea_pin.__all__`` that have no entry in the Python domain."""
    documented = set(app.env.domains["py"].objects)
    missing = [n for n in sea_pin.__all__ if f"sea_pin.{n}" not in documented]
    if missing:
        logger.warning(f"names of sea_pin.__all__ without a documentation entry: {missing}",
                       type="sea_pin", subtype="api")


def build_finished(app: Sphinx, exception: Exception | None) -> None:
    """Copy and check the built tree, check the API, record the notebooks' side files."""
    if exception is not None:
        return
    if app.builder.format == "html":
        copy_and_check_links(app)
        check_public_api(app)
    if NOTEBOOKS.exists():
        record_notebook_side_files()


def _enclosing_object(node: nodes.Node) -> str | None:
    """Full name of the ``sea_pin.NAME`` entry whose description contains ``node``, if any."""
    parent = node.parent
    while parent is not None:
        if isinstance(parent, addnodes.desc):
            for sig in parent.children:
                if isinstance(sig, addnodes.desc_signature) and sig.get("module") == "sea_pin":
                    return sig.get("fullname")
        parent = parent.parent
    return None


def _exported_canonical() -> dict[str, str]:
    """``{canonical dotted name: "sea_pin.NAME"}`` for the classes and functions of __all__."""
    out = {}
    for name in sea_pin.__all__:
        obj = getattr(sea_pin, name)
        if getattr(obj, "__module__", None) and getattr(obj, "__qualname__", None):
            out[f"{obj.__module__}.{obj.__qualname__}"] = f"sea_pin.{name}"
    return out


def _canonical(path: str) -> str | None:
    """Where the object that ``path`` names in Python is documented, or None if it names none.

    ``sea_pin.studies.sweep.run_experiment`` (imported there) is
    ``sea_pin.studies.experiment.run_experiment``, documented as ``sea_pin.run_experiment``.
    """
    parts = path.split(".")
    if parts[0] != "sea_pin":
        return None  # other projects' names cannot resolve here (and are not imported)
    for i in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        name = ".".join(parts[:i])
        break
    else:
        return None
    for attr in parts[i:]:
        try:
            obj = inspect.getattr_static(obj, attr)
        except AttributeError:
            return None
        target = obj.__func__ if isinstance(obj, (classmethod, staticmethod)) else obj
        module, qualname = getattr(target, "__module__", None), getattr(target, "__qualname__", None)
        if (inspect.isclass(target) or inspect.isfunction(target)) and module and qualname:
            name = f"{module}.{qualname}"
        else:
            name = f"{name}.{attr}"
    for prefix, public in _exported_canonical().items():
        if name == prefix or name.startswith(prefix + "."):
            return public + name[len(prefix):]
    return name


def resolve_by_python_name(app: Sphinx, env: Any, node: addnodes.pending_xref,
                           contnode: nodes.Element) -> nodes.Element | None:
    """Resolve a Python reference that Sphinx missed to the object the name denotes in Python.

    The name is looked up, as Python would, in the class and then the module whose docstring
    it is written in; for a re-exported object documented as ``sea_pin.NAME`` that is the
    module defining it. The object found is then referenced where it is documented (its
    defining module, or ``sea_pin.NAME`` for the names of ``__all__``).
    """
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip(".~")
    module, klass = node.get("py:module"), node.get("py:class")
    owner = _enclosing_object(node) if module == "sea_pin" else None
    if owner:
        defining = getattr(getattr(sea_pin, owner.split(".")[0], None), "__module__", None)
        if defining:
            module = defining
    # last, a bare name of the public API (autosummary tables have no module context)
    bases = ([f"{module}.{klass}"] if module and klass else []) + ([module] if module else [])
    bases += ["", "sea_pin"]
    domain = env.domains["py"]
    for base in bases:
        canonical = _canonical(f"{base}.{target}" if base else target)
        if canonical is None:
            continue
        retry = copy.copy(node)
        retry["py:module"] = None
        retry["py:class"] = None
        found = domain.resolve_xref(env, node.get("refdoc", ""), app.builder, node["reftype"],
                                    canonical, retry, contnode)
        if found is not None:
            return found
    return None


def reread_cli_pages(app: Sphinx, env: Any, added: set[str], changed: set[str],
                     removed: set[str]) -> list[str]:
    """Pages with an ``argparse`` directive, read at every build.

    Sphinx cannot see that they depend on the parser's code (autodoc pages do track their
    modules), so an incremental build would keep a stale CLI reference.
    """
    return [doc for doc in env.found_docs
            if "argparse::" in Path(env.doc2path(doc)).read_text(encoding="utf-8", errors="replace")]


def _alias_repr(self: Any) -> str:
    return str(self.name)


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the event handlers (Sphinx extension entry point)."""
    # Sphinx renders an autodoc_type_aliases alias nested in another type (tuple[FloatArray,
    # FloatArray]) by its repr, "TypeAliasForwardRef('numpy.ndarray')"; its name is meant
    from sphinx.util import inspect as sphinx_inspect

    sphinx_inspect.TypeAliasForwardRef.__repr__ = _alias_repr  # type: ignore[method-assign]
    # before napoleon (priority 500) turns the docstrings into reStructuredText
    app.connect("autodoc-process-docstring", read_plain_docstring, priority=400)
    app.connect("autodoc-process-docstring", tidy_napoleon_output, priority=600)
    # before Sphinx looks for source files, and so before autosummary writes its stubs
    app.connect("config-inited", config_inited)
    app.connect("env-get-outdated", reread_cli_pages)
    app.connect("build-finished", build_finished)
    app.connect("missing-reference", resolve_by_python_name)
    app.add_css_file("sea_pin.css")
    return {"version": sea_pin.__version__, "parallel_read_safe": True, "parallel_write_safe": True}
