#!/usr/bin/env bash
# Real faces (docs/evaluation.md, "Real faces"): builds landmark corpora from the videos of people speaking
# in ../shared/data/real-video (their rights stay with their owners: nothing is copied into the project),
# trains on them and judges the models against the lips tracked in held-out video, writing to
# ./demo-out/real:
#   1. one-speaker: the 60 s address, trained on its first 48 s and tested on its last 12
#      (eval --real-faces --test-split 0.2);
#   2. many: every clip (23 takes of 22 people), speakers held out in turn (eval --real-faces
#      --test-voices: the ten given by REAL_FACE_TEST_VOICES, default the HDTF and video-retalking people);
#      The lip-sync libraries a user would pick instead (bench/peers: wawa-lipsync and HeadAudio, in
#      headless chromium at real-time pace, about as long as the ten takes) are judged in the same run;
#   3. model.smm: the model trained on every take of many/ (the speaker-independent model: x on recognised
#      labels, so that its closure rule closes the lips, with CMN).
# Installs and builds as the quick start does. Corpora and the model are kept between runs (delete them to
# rebuild). Skips with a message when ../shared/data/real-video is absent.
set -euo pipefail
cd "$(dirname "$0")/.."
videos=../shared/data/real-video
if [ ! -d "$videos" ]; then
  echo "real-face-demo: $videos not found: nothing to do (the real videos live beside the checkout)"
  exit 0
fi
bash scripts/install-deps.sh
bash scripts/build.sh
sm=./build/speechmesh
out=demo-out/real
mkdir -p $out
trees=${REAL_FACE_TREES:-100}
# Cepstral mean normalisation: the best measured across speakers (docs/evaluation.md); the quick start's
# rig model, when it exists, is judged beside the models in the same runs.
common=(--trees "$trees" --set norm.mode=cmn)
[ -f demo-out/model.smm ] && common+=(--baseline-model demo-out/model.smm)

# 1. One speaker, a held-out tail.
if [ ! -f $out/one-speaker/corpus.toml ]; then
  rm -rf $out/one-speaker
  $sm corpus import-video --corpus $out/one-speaker --video $videos/one-speaker/lieu-address-60s.mp4 --name lieu
fi
$sm corpus info $out/one-speaker | tail -n 3
$sm eval --real-faces --corpus $out/one-speaker --test-split 0.2 "${common[@]}" --out $out/eval-one-speaker

# 2. Many speakers, each held out in turn.
if [ ! -f $out/many/.complete ]; then
  rm -rf $out/many
  for v in $videos/one-speaker/*.mp4 $videos/many-speakers/*.mp4; do
    $sm corpus import-video --corpus $out/many --video "$v"
  done
  touch $out/many/.complete
fi
$sm corpus info $out/many | tail -n 2
voices=${REAL_FACE_TEST_VOICES:-hdtf-RD_Radio2_000,hdtf-RD_Radio34_000,hdtf-WDA_AlexandriaOcasioCortez_000,hdtf-WDA_BobMenendez_000,hdtf-WDA_EdMarkey0_000,hdtf-WDA_KatieHill_000,retalking-1,retalking-2,retalking-4,retalking-5}
node bench/peers/run.mjs --corpus $out/many --takes "$voices" --out $out/peers
$sm eval --real-faces --corpus $out/many --test-voices "$voices" "${common[@]}" --peer-tracks $out/peers \
  --out $out/eval-many

# 3. The speaker-independent model.
if [ ! -f $out/model.smm ] || [ $out/many/corpus.toml -nt $out/model.smm ]; then
  $sm train --corpus $out/many --features x --recognized-labels --set norm.mode=cmn --out $out/model.smm
fi
echo "real-face-demo: done: $out/eval-one-speaker/real-faces.md, $out/eval-many/real-faces.md; the model $out/model.smm"
