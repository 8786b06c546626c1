#!/usr/bin/env bash
# Issue 4's per-clip figures on the virtual suit: every CMU clip of MOCAP, simulated with the MTx suit (seed 1,
# clean lab, the simulator's defaults: foot lock on), processed with the engine's defaults and scored against its
# truth. Prints per clip the sensored segments' orientation RMSE, the heading error from the start, the horizontal
# drift at the end (% of the root's path) and the path, then the medians over the clips (the pirouette clip 05_06,
# whose gyroscopes clip, is listed but left out of the medians: docs/body_engine.md).
#
#   eval/clip_sweep.sh OUT_DIR              # each clip played once (3-10 m of travel)
#   DURATION=60 eval/clip_sweep.sh OUT_DIR  # each clip repeated for 60 s ("looped where a clip is short")
#
# KINETRACK: the CLI (default build/apps/kinetrack); MOCAP: the clips (default ../shared/data/mocap);
# PROCESS_ARGS: more `kinetrack process` options (e.g. "--config c.yaml"); SIMULATE_ARGS: more `simulate` options.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
K="${KINETRACK:-$here/build/apps/kinetrack}"
M="${MOCAP:-$here/../shared/data/mocap}"
out="${1:?usage: clip_sweep.sh OUT_DIR}"
read -r -a pargs <<< "${PROCESS_ARGS:-}"
read -r -a sargs <<< "${SIMULATE_ARGS:-}"
duration="${DURATION:-0}"
[ -x "$K" ] || { echo "clip_sweep: no kinetrack at $K (set KINETRACK)" >&2; exit 2; }
shopt -s nullglob
clips=("$M"/*.bvh)
[ ${#clips[@]} -gt 0 ] || { echo "clip_sweep: no .bvh clips in $M (set MOCAP)" >&2; exit 2; }
mkdir -p "$out"
table="$out/table.txt"
: > "$table"
printf '%-42s %10s %10s %9s %8s\n' clip sensored from_start drift_% path_m
for bvh in "${clips[@]}"; do
  n="$(basename "$bvh" .bvh)"
  "$K" simulate --motion "$bvh" --suit full_body_mtx --duration "$duration" -o "$out/$n.ktr" \
    --created 2026-01-01T00:00:00Z --progress off "${sargs[@]}" > "$out/$n.simulate.txt" 2>&1
  "$K" process "$out/$n.ktr" -o "$out/${n}_out" --declination 3 -q --no-csv "${pargs[@]}" > "$out/$n.process.txt" 2>&1
  "$K" evaluate body --truth "$out/${n}_truth.ktr" --est "$out/${n}_out/results.ktr" > "$out/$n.evaluate.txt" 2>&1
  s=$(sed -nE 's/^SENSORED .*orientation ([0-9.]+) deg.*/\1/p' "$out/$n.evaluate.txt")
  h=$(sed -nE 's/^SENSORED .*heading from the start ([0-9.]+) deg.*/\1/p' "$out/$n.evaluate.txt")
  d=$(sed -nE 's/^SUMMARY .*drift ([0-9.na-]+) % at the end.* over ([0-9.na-]+) m.*/\1 \2/p' "$out/$n.evaluate.txt")
  printf '%-42s %10s %10s %9s %8s\n' "$n" "${s:--}" "${h:--}" ${d:-- -} | tee -a "$table"
done
median() { sort -g | awk '{a[NR] = $1} END {if (NR == 0) print "-"; else if (NR % 2) print a[(NR + 1) / 2]; else printf "%.3f\n", (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
kept=$(grep -v '05_06' "$table" || true)
echo "median over $(echo "$kept" | grep -c . ) clips (05_06 left out): sensored $(echo "$kept" | awk '{print $2}' | median) deg," \
  "heading from the start $(echo "$kept" | awk '{print $3}' | median) deg, drift $(echo "$kept" | awk '{print $4}' | median) %"
