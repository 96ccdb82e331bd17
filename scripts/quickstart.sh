#!/usr/bin/env bash
# Quick start on a fresh Debian 12 machine: installs the dependencies, builds, and runs the current main
# job on built-in data, writing to ./demo-out:
#   - the demo corpus (40 sentences of espeak-ng speech driving the procedural face, captured at 25 fps),
#     built once and kept (delete demo-out/corpus to rebuild it), then checked with `corpus info`;
#   - the speech features X = [C, S] and the MFCCs of its first sentence.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
mkdir -p demo-out
if [ ! -f demo-out/corpus/corpus.toml ]; then
  rm -rf demo-out/corpus
  ./build/speechmesh corpus synth --out demo-out/corpus
fi
./build/speechmesh corpus info demo-out/corpus | tail -n 3
s=demo-out/corpus/sentences/s001
./build/speechmesh features --audio $s/audio.wav --what mfcc --out demo-out/s001-mfcc.csv
./build/speechmesh features --audio $s/audio.wav --labels $s/labels.lab --what x --out demo-out/s001-x.csv
echo "quickstart: done; the demo corpus is in demo-out/corpus, the features of its first sentence in demo-out/"
