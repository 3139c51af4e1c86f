#!/usr/bin/env bash
# Set up and run the whole check suite: lint, type checks, tests with doctests, docs build.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install --quiet --disable-pip-version-check torch==2.13.0
python -m pip install --quiet --disable-pip-version-check -e ".[test,docs,dev]"
echo "== ruff"
ruff check kornia_selc tests benchmarks examples docs conftest.py
echo "== mypy"
mypy
echo "== pytest"
python -m pytest -q
echo "== sphinx"
sphinx-build -W -q -b html docs docs/_build/html
echo "all checks passed"
