#!/usr/bin/env bash
# GPU check for a host with a real GPU: release build, the backend parity suite on the hardware
# adapter, then `actionspot bench --backend gpu --size full`, and one summary table.
#
#   scripts/gpu-check.sh            # hardware adapter (fails if there is none)
#   ADAPTER=software SIZE=small scripts/gpu-check.sh   # plumbing check on lavapipe
#
# Env: ADAPTER=hardware|software (default hardware), SIZE=full|small (default full),
# CARGO_TARGET_DIR as usual. Exit code: non-zero if the build, a test or the bench fails.
set -euo pipefail
cd "$(dirname "$0")/.."

ADAPTER=${ADAPTER:-hardware}
SIZE=${SIZE:-full}
case "$ADAPTER" in
  hardware) BACKEND=gpu ;;
  software) BACKEND=software ;;
  *) echo "ADAPTER must be hardware or software, not '$ADAPTER'" >&2; exit 2 ;;
esac
TARGET=${CARGO_TARGET_DIR:-target}
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-$OUT}

echo "== build (release)"
cargo build --release --quiet
cargo test --release --no-run --quiet --test backends --test shaders 2>/dev/null || \
  cargo test --release --no-run --test backends --test shaders

echo "== shader validation (naga)"
cargo test --release --quiet --test shaders

echo "== parity suite on the $ADAPTER adapter"
# The GPU tests fail (instead of skipping) when the adapter is missing.
ACTIONSPOT_TEST_ADAPTER=$ADAPTER ACTIONSPOT_REQUIRE_GPU=1 \
  cargo test --release --test backends -- --nocapture gpu_software 2>&1 | tee "$OUT/tests.log" | \
  grep -E "GPU tests run on|worst PHMM|test result|panicked|FAILED" || true
grep -q "test result: ok" "$OUT/tests.log" || { echo "parity suite FAILED (log: see above)" >&2; exit 1; }
tests_line=$(grep "test result" "$OUT/tests.log" | tail -1)
phmm_line=$(grep "worst PHMM" "$OUT/tests.log" | grep -v "^cpu" | tail -1 || true)

echo "== bench --backend $BACKEND --size $SIZE"
"$TARGET/release/actionspot" bench --backend "$BACKEND" --size "$SIZE" --json > "$OUT/bench.json"

echo
echo "== summary"
echo "parity: $tests_line"
echo "phmm:   ${phmm_line:-n/a}"
python3 - "$OUT/bench.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
g = r.get("gpu")
if g is None:
    sys.exit("bench ran without a GPU")
a = g["adapter"]
print(f"card:   {a['name']} ({a['backend']}, {a['device_type']}, driver {a['driver']}); "
      f"device + pipelines {g['setup_s'] * 1e3:.1f} ms")
print(f"cpu:    {r['cpu']}")
rows = r["rows"]
cpu = {(x["kernel"], x["case"]): x for x in rows if not x["backend"].startswith("gpu")}
hdr = f"{'kernel':<13} {'case':<42} {'cpu elem/s':>11} {'gpu elem/s':>11} {'gpu kernel':>11} {'gpu/cpu':>8} {'check':>6}"
print(hdr)
print("-" * len(hdr))
bad = 0
for x in rows:
    if not x["backend"].startswith("gpu"):
        continue
    c = cpu[(x["kernel"], x["case"])]
    ok = "ok" if x.get("matches_cpu") else "DIFF"
    bad += ok != "ok"
    print(f"{x['kernel']:<13} {x['case']:<42} {c['throughput']:>11.3e} {x['throughput']:>11.3e} "
          f"{x['kernel_throughput']:>11.3e} {x['ratio_vs_cpu']:>7.2f}x {ok:>6}")
sys.exit(1 if bad else 0)
PY
