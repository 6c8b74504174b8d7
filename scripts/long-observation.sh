#!/usr/bin/env bash
# Write a long labelled observation: data/ recordings laid end to end, repeated, re-timed at
# 30 Hz, each label written `task.action` so `actionspot extract --truth` scores it (hits,
# false alarms, misses per action; docs/kit.md "Long inputs" uses it for memory measurements).
#
#   scripts/long-observation.sh OUT.csv [SAMPLES]             # every recording of data/
#   scripts/long-observation.sh --held-out OUT.csv [SAMPLES]  # a held-out quarter only
#
# SAMPLES defaults to 1,080,000 (10 hours at 30 Hz); 0 lays each recording once.
#
# The default observation is built from every recording, so models trained on data/ have seen
# all of it: figures on it are optimistic. --held-out builds it from every 4th recording of each
# task (rec_003, rec_007, ...) and writes OUT.train.txt listing the others, to train on:
#   scripts/long-observation.sh --held-out long.csv 54000
#   actionspot train data --recordings long.train.txt --out models-heldout
#   actionspot extract --models models-heldout long.csv --truth
#
# The 10-hour timing of issue 12 (target <= 4 minutes on the CPU, docs/performance.md "PHMM forward on the CPU"):
#   actionspot train data --out models
#   scripts/long-observation.sh long10h.csv
#   /usr/bin/time -v actionspot extract --models models long10h.csv --all --backend cpu --json > out.json
set -euo pipefail
cd "$(dirname "$0")/.."
HELD=0
if [ "${1:-}" = "--held-out" ]; then HELD=1; shift; fi
OUT=${1:?usage: scripts/long-observation.sh [--held-out] OUT.csv [SAMPLES]}
N=${2:-1080000}
files=()
: > "${OUT%.csv}.train.txt.tmp"
for task in data/*/; do
  task=$(basename "$task")
  k=0
  for f in data/"$task"/*.csv; do
    if [ "$HELD" = 0 ] || [ $((k % 4)) = 3 ]; then
      files+=("$f")
    else
      echo "$task/$(basename "$f" .csv)" >> "${OUT%.csv}.train.txt.tmp"
    fi
    k=$((k + 1))
  done
done
if [ "$HELD" = 1 ]; then
  mv "${OUT%.csv}.train.txt.tmp" "${OUT%.csv}.train.txt"
else
  rm -f "${OUT%.csv}.train.txt.tmp"
fi
# The endless `cat` ends on SIGPIPE once awk has its N samples: not a failure. awk learns each
# recording's task from the header line printed before it.
set +o pipefail
{
  echo "t,event,x,y,z,label"
  while :; do
    for f in "${files[@]}"; do
      echo "#task $(basename "$(dirname "$f")")"
      cat "$f"
    done
    [ "$N" = 0 ] && break
  done | awk -F, -v n="$N" '
    /^#task / { task = $0; sub(/^#task /, "", task); next }
    $1 == "t" { next }                      # header of each recording
    {
      label = ($6 == "") ? "" : task "." $6
      printf "%.6f,%s,%s,%s,%s,%s\n", k / 30.0, $2, $3, $4, $5, label
      if (++k == n) exit
    }'
} > "$OUT"
echo "wrote $(($(wc -l < "$OUT") - 1)) samples from ${#files[@]} recordings to $OUT" >&2
if [ "$HELD" = 1 ]; then echo "train on the others: ${OUT%.csv}.train.txt" >&2; fi
