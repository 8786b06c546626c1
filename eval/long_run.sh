#!/usr/bin/env bash
# Issue 4's long-run targets on the virtual suit (docs/long_runs.md): simulate, process (real-time filter) and
# evaluate, then per-5-minute figures from the error series.
#
#   eval/long_run.sh chain   OUT_DIR   # 30 minutes of chained CMU clips, MTx suit, clean lab
#   eval/long_run.sh steel   OUT_DIR   # 3 clips on the steel floor (sim/scenes/steel_floor.yaml)
#   eval/long_run.sh nomag   OUT_DIR   # 10 minutes of the chain, processed with the magnetometers off
#
# KINETRACK: the CLI (default build/apps/kinetrack); MOCAP: the CMU clips (default ../shared/data/mocap);
# PROCESS_ARGS: more `kinetrack process` options (e.g. "--covariance per_sensor" to compare filters). process runs
# with --no-csv (the CSV files of the 30-minute chain are 2.7 GB): results.ktr, summary.json and calibration.txt.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
K="${KINETRACK:-$here/build/apps/kinetrack}"
read -r -a extra <<< "${PROCESS_ARGS:-}"
M="${MOCAP:-$here/../shared/data/mocap}"
mode="${1:?usage: long_run.sh chain|steel|nomag OUT_DIR}"
out="${2:?usage: long_run.sh chain|steel|nomag OUT_DIR}"
mkdir -p "$out"
created=2026-01-01T00:00:00Z
# The chain: walks, runs, turns, a sit-down, stepping down (every clip starts and ends on the floor; the stair
# climb 143_17 ends 0.5 m up and the cartwheels/dance/jumps are left out of the chain, docs/long_runs.md).
chain=(cmu_02_01_walk cmu_01_01_forward_jumps_turn_around cmu_02_03_runjog cmu_143_18_sit_down_get_up
       cmu_03_02_walk_uneven_terrain cmu_35_17_runjog cmu_141_08_step_on_walk_down cmu_13_26_direct_traffic_wave
       cmu_49_04_run_leap)
motions=()
for c in "${chain[@]}"; do motions+=("$M/$c.bvh"); done

run() {  # name, scene, duration (0: off), process config ("" none)
  local name="$1" scene="$2" dur="$3" cfg="$4"
  local t0 t1 t2
  t0=$(date +%s.%N)
  "$K" simulate --motion "${motions[@]}" --suit full_body_mtx --path "$scene" --duration "$dur" --no-sensor-truth \
    -o "$out/$name.ktr" --created "$created" --progress off --json > "$out/${name}_simulate.json"
  t1=$(date +%s.%N)
  if [ -n "$cfg" ]; then
    "$K" process "$out/$name.ktr" -o "$out/${name}_out" --declination 3 --no-csv --config "$cfg" -q "${extra[@]}" \
      > "$out/${name}_process.txt" 2>&1
  else
    "$K" process "$out/$name.ktr" -o "$out/${name}_out" --declination 3 --no-csv -q "${extra[@]}" \
      > "$out/${name}_process.txt" 2>&1
  fi
  t2=$(date +%s.%N)
  "$K" evaluate body --truth "$out/${name}_truth.ktr" --est "$out/${name}_out/results.ktr" \
    --json "$out/${name}_metrics.json" --series "$out/${name}_series.csv" > "$out/${name}_evaluate.txt" 2>&1
  python3 "$here/eval/long_run_windows.py" "$out/${name}_series.csv" --window 300 --json "$out/${name}_windows.json" \
    | tee "$out/${name}_windows.txt"
  echo "$name: simulate $(echo "$t1 - $t0" | bc) s, process $(echo "$t2 - $t1" | bc) s wall"
}

case "$mode" in
  chain) run chain30 "$here/sim/scenes/long_run.yaml" 0 "" ;;
  nomag)
    printf 'body:\n  use_magnetometer: false\n' > "$out/nomag.yaml"
    run nomag10 "$here/sim/scenes/lab.yaml" 600 "$out/nomag.yaml" ;;
  steel)
    for c in cmu_02_01_walk cmu_143_18_sit_down_get_up cmu_01_01_forward_jumps_turn_around; do
      motions=("$M/$c.bvh")
      run "steel_$c" "$here/sim/scenes/steel_floor.yaml" 0 ""
      run "lab_$c" "$here/sim/scenes/lab.yaml" 0 ""
    done ;;
  *) echo "long_run.sh: unknown mode '$mode' (chain, steel, nomag)" >&2; exit 2 ;;
esac
