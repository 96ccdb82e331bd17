#!/usr/bin/env bash
# The live demo (the last step of quickstart.sh; needs the build and demo-out/model.smm): speechmeshd with
# the text-to-speech source, three sentences spoken through it, what it streamed recorded by
# `speechmesh sub` as demo-out/live.glb, and a short report in demo-out/live-report.txt. Then the path of a
# microphone: a held-out recording replayed at real-time pace without its labels, which the daemon's phone
# recogniser makes (demo-out/live-recognized.glb, and its lines in the report), through the paper window's
# model and the live budget's (demo-out/live-budget.glb): the report puts their mouth-to-face latency side
# by side.
set -euo pipefail
cd "$(dirname "$0")/.."
# The live demo, on ports of its own so that it does not meet a speechmeshd already running.
pub=tcp://127.0.0.1:15570 ing=tcp://127.0.0.1:15571 ctl=tcp://127.0.0.1:15572
./build/speechmeshd --model demo-out/model.smm --source tts --publish $pub --ingest $ing --control $ctl \
  --log-level warn 2> demo-out/speechmeshd.log &
daemon=$!
trap 'kill $daemon 2>/dev/null || true' EXIT
for _ in $(seq 50); do ./build/speechmesh status --to $ctl > /dev/null 2>&1 && break; sleep 0.1; done
./build/speechmesh sub --endpoint $pub --stream default --timeout 14 --out demo-out/live.glb --model demo-out/model.smm \
  > demo-out/live-sub.txt 2> /dev/null &
sub=$!
sleep 1
for text in "Bob paid me a bit more for the maps." "The birch canoe slid on the smooth planks." \
            "Please move the lamp by the window."; do
  ./build/speechmesh say "$text" --to $ctl
done
wait $sub
./build/speechmesh status --to $ctl > demo-out/live-status.txt
kill -INT $daemon
wait $daemon
trap - EXIT

# Audio alone, as from a microphone: the recogniser labels it. Through the paper window's model, then the
# live budget's (demo-out/model-live.smm, when the quick start has made it).
wav=demo-out/corpus/sentences/s040-flite-slt/audio.wav
recognized() {  # MODEL OUT: the file source at real time into speechmeshd, recorded and its status kept
  ./build/speechmeshd --model "$1" --source file --set file.audio=$wav --publish $pub --ingest $ing \
    --control $ctl --log-level warn 2>> demo-out/speechmeshd.log &
  daemon=$!
  trap 'kill $daemon 2>/dev/null || true' EXIT
  for _ in $(seq 50); do ./build/speechmesh status --to $ctl > /dev/null 2>&1 && break; sleep 0.1; done
  ./build/speechmesh sub --endpoint $pub --stream default --timeout 20 --idle-timeout 2 --out "$2.glb" \
    --model "$1" > "$2-sub.txt" 2> /dev/null || true
  ./build/speechmesh status --to $ctl > "$2-status.txt"
  kill -INT $daemon
  wait $daemon
  trap - EXIT
}
recognized demo-out/model.smm demo-out/live-recognized
[ -f demo-out/model-live.smm ] && recognized demo-out/model-live.smm demo-out/live-budget
{
  echo "speechmeshd live demo (source tts, 3 sentences, recorded by speechmesh sub for 14 s):"
  grep -E '^frames' demo-out/live-sub.txt
  grep -E 'look-ahead' demo-out/live-status.txt
  grep -E '^  default' demo-out/live-status.txt
  echo "the same model on $wav without labels (source file, real time; labels from the phone recogniser):"
  grep -E '^frames' demo-out/live-recognized-sub.txt || true
  grep -E '^  ' demo-out/live-recognized-status.txt
  if [ -f demo-out/live-budget-status.txt ]; then
    echo "the live budget's model (demo-out/model-live.smm) on the same audio; 'audio to face' is mouth to face:"
    grep -E 'live budget' demo-out/live-budget-status.txt || true
    grep -E '^  ' demo-out/live-budget-status.txt
  fi
} > demo-out/live-report.txt
cat demo-out/live-report.txt
