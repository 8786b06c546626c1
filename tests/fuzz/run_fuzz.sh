#!/usr/bin/env bash
# A short libFuzzer run of one byte-level parser, as a CTest (the suite builds with g++; libFuzzer needs clang, so
# the harness is compiled here with clang++, outside CMake).
# Usage: run_fuzz.sh REPO BUILD_DIR NAME RUNS CORPUS_DIR HARNESS.cpp [SOURCE.cpp ...] [-- EXTRA_FLAGS ...]
#   Compiles HARNESS + SOURCES with -fsanitize=fuzzer,address,undefined into BUILD_DIR/fuzz/NAME (cached while the
#   inputs are unchanged), copies the seed corpus to a scratch folder and tries RUNS inputs with a fixed seed: a count,
#   not a duration, so that every machine tries the same inputs (a time limit made the run depend on the machine's
#   speed). A crash, a sanitizer report, an allocation past the memory limit or a leak fails the test (libFuzzer
#   exits non-zero and prints the reproducer); 120 s is a safety cap only.
#   Exit 77 (CTest skip) when clang++ with libFuzzer is not installed (scripts/deps.sh test installs it).
set -euo pipefail
repo=$1 build=$2 name=$3 runs=$4 corpus=$5 harness=$6
shift 6
sources=()
extra=()
while [ $# -gt 0 ]; do
  if [ "$1" = "--" ]; then shift; extra=("$@"); break; fi
  sources+=("$1"); shift
done
cxx=""
for c in clang++ clang++-14; do command -v "$c" >/dev/null 2>&1 && { cxx=$c; break; }; done
if [ -z "$cxx" ]; then echo "SKIP: clang++ not installed (scripts/deps.sh test installs it)"; exit 77; fi
out="$build/fuzz"
mkdir -p "$out"
bin="$out/$name"
stamp=$(cat "$harness" "${sources[@]}" | sha1sum | cut -c1-16)-$(echo "${extra[*]:-}" | sha1sum | cut -c1-8)
if [ ! -x "$bin" ] || [ "$(cat "$bin.stamp" 2>/dev/null)" != "$stamp" ]; then
  echo "==> fuzz $name: compiling with $cxx"
  if ! "$cxx" -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
      -I"$repo" -I/usr/include/eigen3 "$harness" "${sources[@]}" "${extra[@]}" -o "$bin" 2>"$out/$name.log"; then
    if grep -q "libclang_rt.fuzzer\|cannot find -l.*fuzzer\|unsupported option '-fsanitize=fuzzer'" "$out/$name.log"; then
      echo "SKIP: $cxx has no libFuzzer runtime (libclang-rt-14-dev)"; exit 77
    fi
    cat "$out/$name.log"; exit 1
  fi
  echo "$stamp" > "$bin.stamp"
fi
work=$(mktemp -d)
trap 'rm -rf "$work" "$work.log"' EXIT
[ -d "$corpus" ] && cp -r "$corpus/." "$work/"
echo "==> fuzz $name: $runs inputs from $(ls "$work" | wc -l) seed inputs"
# Fixed seed and run count: the same inputs every time (deterministic test); -max_len bounds one input.
log="$work.log"
rc=0
"$bin" -seed=1 -runs="$runs" -error_exitcode=1 -timeout_exitcode=1 -max_total_time=120 -max_len=4096 \
  -print_final_stats=1 -artifact_prefix="$out/$name-" "$work" >"$log" 2>&1 || rc=$?
# The first report (what went wrong, with the top of its stack) and the final statistics.
grep -m1 -A8 "ERROR: \|runtime error" "$log" || true
tail -8 "$log"
rm -f "$log"
exit $rc
