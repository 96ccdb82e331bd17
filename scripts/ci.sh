#!/usr/bin/env bash
# What CI runs (.ci/run): the whole matrix, each in its own build directory. Tests are chosen by their CTest
# labels (tests/CMakeLists.txt says what each label means), so a new test lands in every step its labels
# allow:
#   1. every test on the Release build (NDEBUG, -Werror): scripts/test.sh
#   2. AddressSanitizer + UndefinedBehaviorSanitizer: all but device, browser, decoder and timing tests,
#      which run once, in step 1 (devices and wall-clock timing are what a sanitizer's slowdown blurs; node,
#      chromium, PocketSphinx, FFmpeg and dlib are not instrumented)
#   3. ThreadSanitizer: the `threaded` tests, but not those that run the `speechmesh` program (cli), which
#      is not built there; only the programs of the threaded tests are built (the tests_threaded target)
#   4. every fuzz target for FUZZ_SECONDS (default 20) under libFuzzer: scripts/fuzz.sh
# Each step prints its time; the script stops at the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
release_only="device|browser|decoder|timing"
step() {
  local name=$1
  shift
  local t0=$SECONDS
  echo "=== ci: $name"
  "$@"
  echo "=== ci: $name passed in $((SECONDS - t0)) s"
}
step "release build and tests" bash scripts/test.sh
step "asan + ubsan" bash scripts/sanitize.sh asan -LE "$release_only"
# The soak runs a minute of media per stream under TSan (5 in the release run).
export SPEECHMESH_SOAK_MINUTES=1
export SANITIZE_TARGETS="tests_threaded"
step "tsan (threaded tests)" bash scripts/sanitize.sh tsan -L threaded -LE "cli|$release_only"
step "fuzz ${FUZZ_SECONDS:-20} s per target" bash scripts/fuzz.sh "${FUZZ_SECONDS:-20}"
echo "=== ci: all passed in $SECONDS s"
