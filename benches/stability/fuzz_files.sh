#!/usr/bin/env bash
# The long campaign of the file fuzzers: crafted checkpoints resumed and mangled scene
# files loaded (the CI runs 2,000 examples of each). Prints hypothesis's statistics.
#   bash benches/stability/fuzz_files.sh [EXAMPLES]
set -euo pipefail
cd "$(dirname "$0")/../.."
n="${1:-20000}"
HPM_FUZZ_FILES="$n" HPM_FUZZ_SCENES="$n" python -m pytest -q -p no:cacheprovider \
    tests/test_fuzz_files.py "tests/test_fuzz.py::test_the_scene_loader_names_every_problem" \
    --hypothesis-show-statistics
