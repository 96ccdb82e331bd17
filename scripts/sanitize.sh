#!/usr/bin/env bash
# The test suite under a sanitizer, in its own build directory:
#   scripts/sanitize.sh asan   AddressSanitizer + UndefinedBehaviorSanitizer (-fno-sanitize-recover=all), build-asan
#   scripts/sanitize.sh tsan   ThreadSanitizer, build-tsan
# Extra arguments go to ctest (e.g. -R Daemon). SANITIZE_TARGETS, if set, names the only targets to build
# (the test programs the ctest arguments select; a test whose program is not built is not run). Libraries that are not instrumented (libzmq, spdlog,
# PortAudio, JACK, espeak-ng) are named in tests/sanitizers/tsan.supp; a report anywhere else fails the run.
# The tests that run node and chromium are not built (SPEECHMESH_BROWSER_TESTS=OFF): no sanitizer sees into
# them, and CI runs them in the release step. Nor are the fuzz targets' replay drivers
# (SPEECHMESH_FUZZ_REPLAY=OFF): the release step replays their corpora, and scripts/fuzz.sh runs every
# corpus input again under clang's AddressSanitizer and UndefinedBehaviorSanitizer before it fuzzes.
# The sanitizer builds optimise at -O1: GCC compiles the sanitizers' checks a third faster than at -O2
# (Boost.Beast's gateway: 105 s against 155 s), which outweighs the slower test run.
set -euo pipefail
cd "$(dirname "$0")/.."
kind=${1:?usage: sanitize.sh asan|tsan [ctest args]}
shift
case "$kind" in
  asan) flags="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer" ;;
  tsan) flags="-fsanitize=thread" ;;
  *) echo "sanitize.sh: unknown sanitizer '$kind' (asan or tsan)" >&2; exit 2 ;;
esac
dir=build-$kind
cmake -S . -B $dir -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
  -DCMAKE_CXX_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="$flags" -DSPEECHMESH_BUILD_BENCH=OFF -DSPEECHMESH_BROWSER_TESTS=OFF -DSPEECHMESH_FUZZ_REPLAY=OFF \
  -DSPEECHMESH_WERROR=ON > $dir.log
if [[ -n "${SANITIZE_TARGETS:-}" ]]; then
  # shellcheck disable=SC2086  # a list of target names
  cmake --build $dir -j"$(nproc)" --target $SANITIZE_TARGETS >> $dir.log
else
  cmake --build $dir -j"$(nproc)" >> $dir.log
fi
supp="$PWD/tests/sanitizers"
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1"
export LSAN_OPTIONS="suppressions=$supp/lsan.supp"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
# Sanitized code runs several times slower: wall-clock limits in the tests stretch by this much.
export SPEECHMESH_TIME_SCALE=5
export TSAN_OPTIONS="suppressions=$supp/tsan.supp:halt_on_error=1:second_deadlock_stack=1"
cd $dir
ctest --output-on-failure -j"$(nproc)" --timeout 600 "$@"
