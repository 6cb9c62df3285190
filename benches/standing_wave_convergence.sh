#!/usr/bin/env bash
# Runs the paper's standing wave at three resolutions (dt = 1e-3 s, 5 s, default solver
# settings) and writes each run folder under benches/results/. Prints a table at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
out=benches/results
for dx in ${DXS:-0.01 0.02 0.04}; do
  hpm-rs run standing-wave --dx "$dx" --quiet --out "$out/standing-wave-dx$dx"
done
python benches/table.py "$out"/standing-wave-dx*
