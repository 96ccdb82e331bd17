#!/usr/bin/env bash
# Builds the fuzz targets with clang's libFuzzer (+ AddressSanitizer and UndefinedBehaviorSanitizer) in
# ./build-fuzz and fuzzes each for SECONDS (default 30), starting from its seed corpus in
# tests/fuzz/corpus/<target> plus its regressions. New inputs go to build-fuzz/work/<target>; a failing
# input is saved as build-fuzz/crashes/<target>/... and the script fails. Usage: scripts/fuzz.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
shift || true
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(protocol model config labels mesh audio web)
flags="-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1"
cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_CXX_FLAGS="$flags" -DSPEECHMESH_FUZZ=ON -DSPEECHMESH_BUILD_BENCH=OFF > build-fuzz.log
cmake --build build-fuzz -j"$(nproc)" --target $(printf 'fuzz_%s ' "${targets[@]}") >> build-fuzz.log
status=0
for t in "${targets[@]}"; do
  mkdir -p build-fuzz/work/$t build-fuzz/crashes/$t
  dirs=(build-fuzz/work/$t tests/fuzz/corpus/$t)
  [ -d tests/fuzz/regressions/$t ] && dirs+=(tests/fuzz/regressions/$t)  # git keeps no empty folder
  if ! ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
      build-fuzz/tests/fuzz/fuzz_$t -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix=build-fuzz/crashes/$t/ "${dirs[@]}" \
      > build-fuzz/$t.log 2>&1; then
    echo "fuzz: $t FAILED; see build-fuzz/$t.log and build-fuzz/crashes/$t/" >&2
    tail -n 30 build-fuzz/$t.log >&2
    status=1
  else
    echo "fuzz: $t: $(grep -E '^stat::number_of_executed_units' build-fuzz/$t.log | awk '{print $2}') runs in ${seconds} s, no failure"
  fi
done
exit $status
