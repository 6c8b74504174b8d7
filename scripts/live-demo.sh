#!/usr/bin/env bash
# Replay a recording at its own speed into `actionspot watch` and show each detection as it is
# decided: observation time of the decision, the action, its window and how long after its end
# it was decided.
#
#   scripts/live-demo.sh MODELS REC.csv [watch flags: --all (default) | --task T | --open | --decode]
#   SPEED=10 scripts/live-demo.sh models data/milk_pouring/rec_003.csv --decode   # 10x faster
#
# ACTIONSPOT names the binary (default ./target/release/actionspot).
set -euo pipefail
if [ $# -lt 2 ]; then
    sed -n '2,9p' "$0" >&2
    exit 2
fi
models=$1
rec=$2
shift 2
bin=${ACTIONSPOT:-./target/release/actionspot}
speed=${SPEED:-1}

# The replay: the header, then each row when its time has come (t relative to the first row).
python3 - "$rec" "$speed" <<'PY' | "$bin" watch --models "$models" "$@" | python3 -c '
import json, sys
for line in sys.stdin:
    d = json.loads(line)
    mark = "provisional" if d.get("provisional") else "final"
    at = d.get("decided_s", d.get("at_s"))
    print(f"[{at:8.2f} s] {mark:11} {d[\"task\"]}/{d[\"action\"]:12} "
          f"{d[\"start_s\"]:8.2f} .. {d[\"end_s\"]:8.2f} s"
          + (f"  decided {at - d[\"end_s\"]:.2f} s after its end" if mark == "final" else ""),
          flush=True)
'
import sys, time
path, speed = sys.argv[1], float(sys.argv[2])
with open(path) as f:
    header = f.readline()
    sys.stdout.write(header)
    cols = header.strip().split(",")
    it = cols.index("t")
    start = time.monotonic()
    t0 = None
    for row in f:
        t = float(row.split(",")[it])
        t0 = t if t0 is None else t0
        wait = (t - t0) / speed - (time.monotonic() - start)
        if wait > 0:
            time.sleep(wait)
        sys.stdout.write(row)
        sys.stdout.flush()
PY
