#!/usr/bin/env bash
# The forest against scikit-learn (Debian's python3-sklearn, run by /usr/bin/python3) on the same features
# from the demo corpus at its default settings (one voice, 40 sentences; built in demo-out/bench-corpus if
# missing, so the figures do not depend on which corpus the quick start left in demo-out/corpus), in one run:
# training time and held-out MSE, single-frame latency and batch throughput, then the ratios.
#   bash bench/forest_vs_sklearn.sh [REPEATS]
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
if ! /usr/bin/python3 -c "import sklearn" 2>/dev/null; then
  if [ "$(id -u)" -eq 0 ]; then apt-get install -y -qq python3-sklearn; else sudo apt-get install -y -qq python3-sklearn; fi
fi
corpus=demo-out/bench-corpus
[ -f $corpus/corpus.toml ] || ./build/speechmesh corpus synth --out $corpus > /dev/null
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# min_samples_leaf 1 on both sides (scikit-learn's default; speechmesh's is 5 since 2026-12-24).
ours=$(./build/bench/forest_bench --corpus $corpus --export "$dir" --repeats "$repeats" --min-leaf 1)
echo "$ours" | grep -v RESULT
theirs=$(/usr/bin/python3 bench/sklearn_forest.py "$dir" "$repeats")
echo "$theirs" | grep -v RESULT
get() { echo "$ours $theirs" | grep -o "$1=[0-9.]*" | cut -d= -f2; }
awk -v ot="$(get ours_train_s)" -v st="$(get sk_train_s)" -v om="$(get ours_mse)" -v sm="$(get sk_mse)" \
    -v o1="$(get ours_one_median_us)" -v s1="$(get sk_one_median_us)" -v ob="$(get ours_batch_us)" -v sb="$(get sk_batch_us)" \
    'BEGIN { printf "ratios: training time %.2f of scikit-learn'"'"'s, held-out MSE %.3f of it, one-frame latency %.4f of it, batch %.2f of it\n", ot/st, om/sm, o1/s1, ob/sb }'
