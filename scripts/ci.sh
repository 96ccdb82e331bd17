#!/usr/bin/env bash
# What CI runs (.ci/run): the whole matrix, each in its own build directory.
#   1. the test suite on the Release build (NDEBUG, -Werror): scripts/test.sh
#   2. the test suite under AddressSanitizer + UndefinedBehaviorSanitizer: scripts/sanitize.sh asan
#   3. the threaded tests under ThreadSanitizer (the daemon, the proxy, faults, soak, the forest's pool,
#      the playback queue): scripts/sanitize.sh tsan -R '...'. Not the web gateway: it hands work between
#      threads through Boost.Asio, whose std::atomic_thread_fence GCC's ThreadSanitizer does not support
#      (-Wtsan), so TSan could neither trust nor refute a report there; its tests run under ASan.
#   4. every fuzz target for FUZZ_SECONDS (default 20) under libFuzzer: scripts/fuzz.sh
# The audio-device tests (JACK, the fake capture helper) and the end-to-end latency test run once, in the
# release step: they measure devices and wall-clock timing, which a sanitizer's slowdown only blurs. The
# glTF validator and the browser test (headless chromium) run there too: their checking happens in node and
# chromium, which no sanitizer instruments.
# Each step prints its time; the script stops at the first failure.
set -euo pipefail
cd "$(dirname "$0")/.."
release_only="AudioDevice|RecordedStreamLatency|Gltf.Validator|WebViewer"
# The recogniser's accuracy, chunking and restart tests, and the recognize command's (100 s under ASan),
# decode many recordings inside PocketSphinx, which is not instrumented: they run in the release step; the
# wrapper's paths run under ASan in the other Recognizer tests (Reset, one long utterance, errors), the
# evaluation and daemon tests.
decode_heavy="Recognizer.PhonesMatch|Recognizer.SegmentsDoNotDepend|Recognizer.UtteranceRestarts|Cli.RecognizeWrites"
# Tracking real video decodes and tracks every frame inside FFmpeg and dlib, which are not instrumented: the
# release step runs it; the decoder's error paths (VideoDecoder.*) run under ASan too.
decode_heavy="$decode_heavy|VideoImport|VideoModel"
step() {
  local name=$1
  shift
  local t0=$SECONDS
  echo "=== ci: $name"
  "$@"
  echo "=== ci: $name passed in $((SECONDS - t0)) s"
}
step "release build and tests" bash scripts/test.sh
step "asan + ubsan" bash scripts/sanitize.sh asan -E "$release_only|$decode_heavy"
# The soak runs a minute of media per stream under TSan (5 in the release run).
export SPEECHMESH_SOAK_MINUTES=1
# Only the programs those tests need are built: not the `speechmesh` command line (nor the web gateway it
# links), so the three tests that run it are left to the release and ASan steps (training there is the
# forest's thread pool, which Forest.* covers under TSan in-process).
# The streaming synthesizer's own tests (StreamSynth.*) are single-threaded core code: they run under
# ASan and in the release step; the threads around it are the daemon's, which Daemon.* cover here.
export SANITIZE_TARGETS="daemon_test daemon_config_test fault_test soak_test forest_test
  realtime_alloc_test capture_test proxy_test spsc_ring_test speechmeshd"
runs_cli="Daemon.AMissingRecogniserModel|Daemon.ThePythonClient|Fault.AKilledOrStarvedTraining|Proxy.TheCommand"
step "tsan (threaded tests)" bash scripts/sanitize.sh tsan -R 'Daemon|Fault|Soak|Forest|Realtime|VoiceQueue|Proxy|SpscRing|Outboxes|WakeWord' \
  -E "$release_only|$runs_cli"
step "fuzz ${FUZZ_SECONDS:-20} s per target" bash scripts/fuzz.sh "${FUZZ_SECONDS:-20}"
echo "=== ci: all passed in $SECONDS s"
