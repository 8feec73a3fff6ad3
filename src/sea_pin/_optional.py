"""Importing the optional dependencies, with an error that says how to install them.

Parts of sea_pin that need a package beyond the base dependencies (``pip install -e .``)
import it through :func:`import_optional`, inside the function that needs it, so that
``import sea_pin`` and the command line work without it. ``tests/test_packaging.py``
checks that every such call names an extra of ``pyproject.toml`` that declares the package.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingDependencyError


def import_optional(module: str, extra: str, *, feature: str) -> ModuleType:
    """Import ``module``, or raise a one-line error naming the extra that installs it.

    Args:
        module: Dotted module name, e.g. ``"dask.distributed"``.
        extra: The ``pyproject.toml`` extra that provides it, e.g. ``"dask"``.
        feature: What needs it, for the message, e.g. ``"sweep --scheduler"``.

    Returns:
        The imported module.

    Raises:
        MissingDependencyError: The module (or one it imports) is not installed.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        why = (str(exc).strip().splitlines() or ["ImportError"])[0]  # one line, whatever the module says
        raise MissingDependencyError(
            f"{feature} needs the optional module {module!r}, which cannot be imported ({why}); "
            f"install it with: pip install 'sea_pin[{extra}]'"
        ) from exc
