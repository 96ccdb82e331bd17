#!/usr/bin/env bash
# Quick start on a fresh Debian 12 machine: installs the dependencies, builds, and runs the current main
# job on built-in data: the demo utterance and its labels, then the speech features X = [C, S] and the
# MFCCs, written to ./demo-out.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
./build/speechmesh demo --out demo-out
./build/speechmesh features --audio demo-out/demo.wav --what mfcc --out demo-out/mfcc.csv
./build/speechmesh features --audio demo-out/demo.wav --labels demo-out/demo.lab --what x --out demo-out/x.csv
echo "quickstart: done; see demo-out/ (demo.wav, demo.lab, mfcc.csv, x.csv)"
