#!/usr/bin/env bash
# The documentation site, from a fresh machine: installs the docs extra, then builds
# docs/_build/html with warnings as errors (nitpicky). The notebooks are executed (cached in
# docs/_build/.jupyter_cache) and `sea-pin reproduce --quick` runs into docs/_build/reproduce;
# both are redone only when the notebooks or the sea_pin source change. A fresh build takes a
# few minutes; `rm -rf docs/_build` starts from scratch.
#   bash scripts/docs.sh                  install, then build
#   bash scripts/docs.sh --no-install     build only (tests/test_docs.py uses this)
# Further arguments go to sphinx-build; $PYTHON (default: python) is the interpreter.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python}"

if [ "${1:-}" = "--no-install" ]; then
    shift
else
    "$PYTHON" -m pip install --quiet --disable-pip-version-check -e ".[docs]"
fi
export MPLBACKEND=Agg
"$PYTHON" -m sphinx -W --keep-going -b html "$@" docs docs/_build/html
echo "docs: open docs/_build/html/index.html"
