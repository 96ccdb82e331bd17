#!/usr/bin/env bash
# The live face in a browser: speechmeshd with the quick start's model (demo-out/model.smm) and
# `speechmesh web` beside it, until Ctrl-C. Open the URL it prints.
#   bash scripts/viewer-demo.sh                 text to speech: a few sentences spoken in turn, again and again
#   bash scripts/viewer-demo.sh --mic           the default microphone (labels from the phone recogniser)
#   bash scripts/viewer-demo.sh --file A.wav [--labels A.lab]   a recording replayed at real time, looping
# The gateway also serves demo-out/ at /files/, so the page plays what synth wrote offline too:
#   http://127.0.0.1:8090/?glb=/files/s040.glb&audio=/files/corpus/sentences/s040-espeak-en-us/audio.wav
# PORT (default 8090) sets the viewer's port; the daemon uses 15570-15572 (as the live demo).
set -euo pipefail
cd "$(dirname "$0")/.."
mode=tts file="" labels=""
while [ $# -gt 0 ]; do
  case $1 in
    --mic) mode=mic ;;
    --file) mode=file file=$2; shift ;;
    --labels) labels=$2; shift ;;
    -h|--help) sed -n 2,9p "$0"; exit 0 ;;
    *) echo "viewer-demo: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
[ -f demo-out/model.smm ] || { echo "viewer-demo: no demo-out/model.smm: run scripts/quickstart.sh first" >&2; exit 1; }
port=${PORT:-8090}
pub=tcp://127.0.0.1:15570 ing=tcp://127.0.0.1:15571 ctl=tcp://127.0.0.1:15572
args=(--model demo-out/model.smm --publish $pub --ingest $ing --control $ctl --log-level warn)
case $mode in
  tts) args+=(--source tts) ;;
  mic) args+=(--source mic) ;;
  file)
    args+=(--source file --set "file.audio=$file" --set file.loop=true)
    [ -n "$labels" ] && args+=(--set "file.labels=$labels")
    ;;
esac
./build/speechmeshd "${args[@]}" 2> demo-out/viewer-demo-daemon.log &
daemon=$!
./build/speechmesh web --listen 127.0.0.1:$port --control $ctl --publish $pub --files demo-out &
web=$!
trap 'kill $web $daemon 2> /dev/null || true; wait 2> /dev/null || true' EXIT INT TERM
for _ in $(seq 100); do ./build/speechmesh status --to $ctl > /dev/null 2>&1 && break; sleep 0.1; done
echo "viewer-demo: open http://127.0.0.1:$port/?stream=default (Ctrl-C stops; daemon log in demo-out/viewer-demo-daemon.log)"
if [ $mode = tts ]; then
  while kill -0 $daemon 2> /dev/null; do
    for text in "Bob paid me a bit more for the maps." "The birch canoe slid on the smooth planks." \
                "Please move the lamp by the window." "My mother made plum jam in the summer."; do
      ./build/speechmesh say "$text" --to $ctl > /dev/null || true
      sleep 4
    done
  done
else
  wait $daemon
fi
