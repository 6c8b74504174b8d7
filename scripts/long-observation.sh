#!/usr/bin/env bash
# Write a long observation for memory measurements (docs/kit.md "Long inputs"): the shipped
# data/ recordings laid end to end, repeated, re-timed at 30 Hz, labels dropped.
#
#   scripts/long-observation.sh OUT.csv [SAMPLES]    # default 1,080,000 = 10 hours at 30 Hz
#
# The 10-hour timing of issue 12 (target <= 4 minutes on the CPU, README "PHMM forward on the CPU"):
#   actionspot train data --out models
#   scripts/long-observation.sh long10h.csv
#   /usr/bin/time -v actionspot extract --models models long10h.csv --all --backend cpu --json > out.json
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: scripts/long-observation.sh OUT.csv [SAMPLES]}
N=${2:-1080000}
files=(data/*/*.csv)
# The endless `cat` ends on SIGPIPE once awk has its N samples: not a failure.
set +o pipefail
{
  echo "t,event,x,y,z"
  while :; do cat "${files[@]}"; done | awk -F, -v n="$N" '
    $1 == "t" { next }                      # header of each recording
    { printf "%.6f,%s,%s,%s,%s\n", k / 30.0, $2, $3, $4, $5; if (++k == n) exit }'
} > "$OUT"
echo "wrote $N samples to $OUT" >&2
