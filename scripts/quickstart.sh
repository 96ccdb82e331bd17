#!/usr/bin/env bash
# Quick start on a fresh Debian 12 machine: installs the dependencies, builds, and runs the current main
# job on built-in data, writing to ./demo-out:
#   1. the demo corpus: 40 sentences, each spoken by seven voices (espeak-ng en-us, en-us+f3, en+m3 and
#      flite's CMU ARCTIC voices slt, rms, awb, kal16), driving the procedural face captured at 25 fps;
#      built once and kept (delete demo-out/corpus to rebuild it), checked with `corpus info`;
#   2. a model trained on 39 of its sentences in every voice (PCA face model + 100-tree forest on
#      X = [C, S], cepstral mean normalisation): the best model on real speech measured here
#      (docs/evaluation.md, "Real voices");
#   3. an animation of the held-out sentence s040 (espeak-ng's voice), synthesised from its audio and
#      labels, as glTF (demo-out/s040.glb: the mean face, 17 morph targets, the weights animated at
#      50 fps) and as CSV;
#   4. the same model for a microphone (demo-out/model-live.smm, `train --latency live`: at most 160 ms
#      from the voice to the face, the phone recogniser included);
#   5. the live demo: speechmeshd with the text-to-speech source, three sentences spoken through it,
#      what it streamed recorded by `speechmesh sub` as demo-out/live.glb, and a short report
#      (demo-out/live-report.txt: frames, latency p50/p99, look-ahead; audio without labels, as from a
#      microphone, through both models).
# The corpus and the models are cached: delete demo-out/corpus or demo-out/model*.smm to rebuild them.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
mkdir -p demo-out
# (A corpus from before the voices lacks s040-espeak-en-us: rebuilt.)
if [ ! -d demo-out/corpus/sentences/s040-espeak-en-us ]; then
  rm -rf demo-out/corpus
  ./build/speechmesh corpus synth --out demo-out/corpus \
    --voices espeak:en-us,espeak:en-us+f3,espeak:en+m3,flite:slt,flite:rms,flite:awb,flite:kal16
fi
./build/speechmesh corpus info demo-out/corpus | tail -n 1
if [ ! -f demo-out/model.smm ] || [ demo-out/corpus/corpus.toml -nt demo-out/model.smm ]; then
  ./build/speechmesh train --corpus demo-out/corpus --exclude 's040-*' --set norm.mode=cmn --out demo-out/model.smm
fi
# The same for a microphone: the live budget, the phone recogniser's lag included (docs/evaluation.md, "Live
# from a microphone").
if [ ! -f demo-out/model-live.smm ] || [ demo-out/corpus/corpus.toml -nt demo-out/model-live.smm ]; then
  ./build/speechmesh train --corpus demo-out/corpus --exclude 's040-*' --set norm.mode=cmn --latency live \
    --out demo-out/model-live.smm
fi
s=demo-out/corpus/sentences/s040-espeak-en-us
./build/speechmesh synth --model demo-out/model.smm --audio $s/audio.wav --labels $s/labels.lab --out demo-out/s040.glb
./build/speechmesh synth --model demo-out/model.smm --audio $s/audio.wav --labels $s/labels.lab --out demo-out/s040.csv

bash scripts/live-demo.sh
echo "quickstart: done: the held-out sentence s040 animated in demo-out/s040.glb (open it in Blender or any glTF viewer);"
echo "            the live stream of the daemon in demo-out/live.glb, its report in demo-out/live-report.txt;"
echo "            the model is demo-out/model.smm ('build/speechmesh model info demo-out/model.smm'), the corpus demo-out/corpus"
echo "quickstart: watch the face live in a browser: run 'bash scripts/viewer-demo.sh' (text to speech; --mic, --file F.wav),"
echo "            then open http://127.0.0.1:8090/?stream=default"
echo "            (offline: http://127.0.0.1:8090/?glb=/files/s040.glb&audio=/files/corpus/sentences/s040-espeak-en-us/audio.wav)"
