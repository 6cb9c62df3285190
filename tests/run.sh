#!/usr/bin/env bash
# Every test, Rust and Python, from a fresh clone: installs what the tests need (the
# package's `test` extra, at the versions of .ci/constraints.txt), builds the extension
# in release into the source tree, checks formatting and lint, then runs both suites.
# Runs in the active virtual environment, or in .venv (made when missing) when none is
# active. Arguments go to pytest (`tests/run.sh -k flags`).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${VIRTUAL_ENV:-}" ]; then
    [ -x .venv/bin/python ] || python3 -m venv .venv
    # shellcheck disable=SC1091
    . .venv/bin/activate
fi
python -m pip install -q --upgrade pip
python -m pip install -q -c .ci/constraints.txt maturin
# The package's dependencies and its `test` extra, through pip under the same constraints.
PIP_CONSTRAINT="$PWD/.ci/constraints.txt" maturin develop --release --extras test
cargo fmt --all -- --check
ruff check python tests benches
cargo test --locked
python -m pytest -q "$@"
