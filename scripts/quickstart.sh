#!/usr/bin/env bash
# Quick start on a fresh Debian 12 machine: installs the dependencies, builds, and runs the current main
# job on built-in data, writing to ./demo-out:
#   1. the demo corpus (40 sentences of espeak-ng speech driving the procedural face, captured at 25 fps),
#      built once and kept (delete demo-out/corpus to rebuild it), checked with `corpus info`;
#   2. a model trained on 39 of its sentences (PCA face model + 100-tree forest on X = [C, S]);
#   3. an animation of the held-out sentence s040, synthesised from its audio and labels, as glTF
#      (demo-out/s040.glb: the mean face, 17 morph targets, the weights animated at 50 fps) and as CSV;
#   4. the live demo: speechmeshd with the text-to-speech source, three sentences spoken through it,
#      what it streamed recorded by `speechmesh sub` as demo-out/live.glb, and a short report
#      (demo-out/live-report.txt: frames, latency p50/p99, look-ahead).
# The corpus and the model are cached: delete demo-out/corpus or demo-out/model.smm to rebuild them.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
mkdir -p demo-out
if [ ! -f demo-out/corpus/corpus.toml ]; then
  rm -rf demo-out/corpus
  ./build/speechmesh corpus synth --out demo-out/corpus
fi
./build/speechmesh corpus info demo-out/corpus | tail -n 1
if [ ! -f demo-out/model.smm ] || [ demo-out/corpus/corpus.toml -nt demo-out/model.smm ]; then
  ./build/speechmesh train --corpus demo-out/corpus --exclude s040 --out demo-out/model.smm
fi
s=demo-out/corpus/sentences/s040
./build/speechmesh synth --model demo-out/model.smm --audio $s/audio.wav --labels $s/labels.lab --out demo-out/s040.glb
./build/speechmesh synth --model demo-out/model.smm --audio $s/audio.wav --labels $s/labels.lab --out demo-out/s040.csv

bash scripts/live-demo.sh
echo "quickstart: done: the held-out sentence s040 animated in demo-out/s040.glb (open it in Blender or any glTF viewer);"
echo "            the live stream of the daemon in demo-out/live.glb, its report in demo-out/live-report.txt;"
echo "            the model is demo-out/model.smm ('build/speechmesh model info demo-out/model.smm'), the corpus demo-out/corpus"
