#!/usr/bin/env bash
# The whole test suite: installs the dependencies if missing, builds with warnings as errors, runs every
# test through CTest and prints its summary. Tests that need ../shared/data skip with a message without it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh -DSPEECHMESH_WERROR=ON
cd build
ctest --output-on-failure -j"$(nproc)"
