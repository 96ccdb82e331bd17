#!/usr/bin/env bash
# Installs every Debian 12 package that speechmesh's build, tests, benchmarks and demo need, then the
# browser viewer's npm packages (pinned in clients/viewer/package-lock.json: three.js, msgpack, and for the
# tests puppeteer-core and the Khronos glTF validator) and the peers' lip-sync libraries that bench/peers
# measures speechmesh beside (bench/peers/package-lock.json) with `npm ci`. The browser tests use Debian's
# chromium; nothing downloads a browser. Idempotent: what is present is left alone. Runs as root, or
# through sudo.
set -euo pipefail

packages=(
  build-essential cmake pkg-config git
  libsndfile1-dev libsamplerate0-dev
  libeigen3-dev libkissfft-dev
  libcli11-dev libtomlplusplus-dev nlohmann-json3-dev
  libspdlog-dev libfmt-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libespeak-ng-dev espeak-ng-data flite1-dev libarchive-dev
  libpocketsphinx-dev libsphinxbase-dev pocketsphinx-en-us
  libmsgpack-cxx-dev libtinygltf-dev libssl-dev libboost-dev liblo-dev
  portaudio19-dev libzmq3-dev cppzmq-dev jackd2 jack-tools libjack-jackd2-dev
  libavformat-dev libavcodec-dev libavutil-dev libswscale-dev libswresample-dev ffmpeg
  libdlib-dev libdlib-data
  python3 python3-zmq python3-msgpack python3-numpy
  clang-format clang libclang-rt-14-dev
  chromium
)
# Node.js and npm for the viewer's packages: Debian's, unless a newer Node.js is already installed.
command -v node > /dev/null 2>&1 || packages+=(nodejs)
command -v npm > /dev/null 2>&1 || packages+=(npm)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

npm_packages() {
  # The viewer's packages and the peers' (bench/peers), exactly as locked; again only when a lock file
  # changed since.
  local dir
  for dir in clients/viewer bench/peers; do
    if cmp -s $dir/package-lock.json $dir/node_modules/.speechmesh-installed 2> /dev/null; then
      echo "install-deps: the npm packages of $dir are installed"
      continue
    fi
    echo "install-deps: npm ci in $dir"
    (cd $dir && npm ci --no-audit --no-fund --loglevel=error && cp package-lock.json node_modules/.speechmesh-installed)
  done
}
cd "$(dirname "$0")/.."

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages already installed"
  npm_packages
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  as_root=()
elif command -v sudo >/dev/null 2>&1; then
  as_root=(sudo)
else
  echo "install-deps: need root or sudo to install: ${missing[*]}" >&2
  exit 1
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${as_root[@]}" apt-get update -qq
"${as_root[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
npm_packages
