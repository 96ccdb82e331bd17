#!/usr/bin/env bash
# Judges a model on every real recording in ../shared/data (human speech with its reference alignment,
# no face ground truth): `speechmesh check-sync --rig-reference` per recording, printed as a markdown table
# of closed_pct, closure_hold_pct, closure_lag_ms, the correlation of mouth opening with loudness, and the
# same for the demo rig's own face on that recording (what a model of the demo face should reproduce), with
# the model's agreement with it (correlation, mean absolute difference of the opening in cm).
#   scripts/check-sync.sh [MODEL] [extra check-sync options, e.g. --closure paper]
# MODEL defaults to demo-out/model.smm (scripts/quickstart.sh makes it).
set -euo pipefail
cd "$(dirname "$0")/.."
model=${1:-demo-out/model.smm}
shift || true
data=../shared/data
[ -d "$data" ] || { echo "check-sync.sh: $data not found" >&2; exit 1; }
[ -f "$model" ] || { echo "check-sync.sh: model '$model' not found (run scripts/quickstart.sh)" >&2; exit 1; }
pairs=("cmu-arctic/arctic_a0009.wav cmu-arctic/arctic_a0009_phone.lab")
for w in "$data"/librivox-alignments/*.wav; do
  b=${w%.wav}
  pairs+=("librivox-alignments/$(basename "$w") librivox-alignments/$(basename "$b").phone.json")
done
pairs+=("praat-textgrids/bobby.wav praat-textgrids/bobby_phones.TextGrid"
        "praat-textgrids/mary.wav praat-textgrids/mary.TextGrid"
        "praat-textgrids/damon_set_test.wav praat-textgrids/damon_set_test.TextGrid")
for p in "${pairs[@]}"; do
  read -r audio labels <<< "$p"
  if ! out=$(./build/speechmesh check-sync --model "$model" --audio "$data/$audio" --labels "$data/$labels" --json --rig-reference "$@" 2>&1); then
    out="{\"error\": $(python3 -c 'import json, sys; print(json.dumps(sys.argv[1]))' "$out")}"
  fi
  echo "$audio $out"
done | python3 -c '
import json, sys
def f(v, p):
    return "n/a" if v is None else "%.*f" % (p, v)
print("| recording | p/b/m | closed_pct | closure_hold_pct | closure_lag_ms | loudness r | rig loudness r | r with rig | opening error vs rig, cm |")
print("|---|---|---|---|---|---|---|---|---|")
rows = []
for line in sys.stdin:
    name, text = line.split(" ", 1)
    j = json.loads(text)
    if "error" in j:
        print("| %s | error: %s | | | | | | | |" % (name, j["error"].strip().replace("|", "/")))
        continue
    print("| %s | %d | %s | %s | %s | %s | %s | %s | %s |" % (name, j["bilabials"], f(j["closed_pct"], 0),
          f(j["closure_hold_pct"], 0), f(j["closure_lag_ms"], 0), f(j["loudness_corr"], 2),
          f(j["rig_loudness_corr"], 2), f(j["rig_opening_corr"], 2), f(j["rig_opening_mae"], 3)))
    rows.append(j)
def mean(k):
    v = [r[k] for r in rows if r.get(k) is not None]
    return sum(v) / len(v) if v else None
if rows:
    print("| mean (min loudness r %s) | %d | %s | %s | %s | %s | %s | %s | %s |" % (
          f(min(r["loudness_corr"] for r in rows), 2), sum(r["bilabials"] for r in rows), f(mean("closed_pct"), 0),
          f(mean("closure_hold_pct"), 0), f(mean("closure_lag_ms"), 0), f(mean("loudness_corr"), 2),
          f(mean("rig_loudness_corr"), 2), f(mean("rig_opening_corr"), 3), f(mean("rig_opening_mae"), 3)))
'
