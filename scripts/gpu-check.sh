#!/usr/bin/env bash
# GPU check for a host with a real GPU, in one time-bounded run: release build, the GPU parity
# suite on the adapter (GPU vs CPU oracle), the kernel bench (PHMM forward state-sample
# updates/s, PSM search), the extraction bench on 30 minutes (CPU and GPU) and on 10 hours (GPU
# only), then one summary. Every step has its own time limit; a step that fails or runs out of
# time is marked in the summary, the others still run, and the exit code is non-zero.
#
#   scripts/gpu-check.sh                                  # hardware adapter (fails if none)
#   ADAPTER=software SIZE=small scripts/gpu-check.sh      # plumbing check on lavapipe
#
# Env: ADAPTER=hardware|software (default hardware); SIZE=full|small (default full: kernel bench
# --size full, extraction on 54,000 and 1,080,000 samples = 30 min and 10 h at 30 Hz; small:
# --size small, 2,000 and 6,000 samples); STEP_TIMEOUT seconds per step (default 900; the
# build gets 3x); SKIP_TESTS=1 skips the parity suite; CARGO_TARGET_DIR as usual.
# Needs cargo, python3 and coreutils' timeout. Takes about 3 min of build on 16 cores, then
# well under a minute per step on an H100-class GPU (the 30-minute CPU row: seconds to a minute).
set -euo pipefail
cd "$(dirname "$0")/.."

ADAPTER=${ADAPTER:-hardware}
SIZE=${SIZE:-full}
STEP_TIMEOUT=${STEP_TIMEOUT:-900}
case "$ADAPTER" in
  hardware) BACKEND=gpu ;;
  software) BACKEND=software ;;
  *) echo "gpu-check: ADAPTER must be hardware or software, not '$ADAPTER'" >&2; exit 2 ;;
esac
case "$SIZE" in
  full) SHORT=54000; LONG=1080000 ;;
  small) SHORT=2000; LONG=6000 ;;
  *) echo "gpu-check: SIZE must be full or small, not '$SIZE'" >&2; exit 2 ;;
esac
for tool in cargo python3 timeout; do
  command -v "$tool" >/dev/null || { echo "gpu-check: $tool not found" >&2; exit 2; }
done
TARGET=${CARGO_TARGET_DIR:-target}
BIN="$TARGET/release/actionspot"
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
if [ -z "${XDG_RUNTIME_DIR:-}" ]; then
  export XDG_RUNTIME_DIR="$OUT/xdg"
  mkdir -p "$XDG_RUNTIME_DIR"
  chmod 700 "$XDG_RUNTIME_DIR"
fi
STATUS=()   # "step: ok|FAILED (rc)|TIMEOUT (s)" lines for the summary
failed=0

# step NAME LIMIT CMD...: run CMD with a time limit; stdout in $OUT/NAME.out, stderr in
# $OUT/NAME.err (their tails shown).
step() {
  local name=$1 limit=$2; shift 2
  echo "== $name (limit ${limit}s)"
  local t0 rc=0
  t0=$(date +%s)
  timeout --kill-after=10 "$limit" "$@" > "$OUT/$name.out" 2> "$OUT/$name.err" || rc=$?
  local secs=$(( $(date +%s) - t0 ))
  tail -n 20 "$OUT/$name.err"
  tail -n 20 "$OUT/$name.out"
  if [ "$rc" -eq 0 ]; then
    STATUS+=("$name: ok (${secs}s)")
  elif [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
    STATUS+=("$name: TIMEOUT after ${limit}s")
    failed=1
  else
    STATUS+=("$name: FAILED (exit $rc, ${secs}s)")
    failed=1
  fi
  return 0
}

step build $((3 * STEP_TIMEOUT)) cargo build --release --bin actionspot
if [ ! -x "$BIN" ]; then
  echo "gpu-check: no binary at $BIN after the build" >&2
  printf '%s\n' "${STATUS[@]}"
  exit 1
fi
if [ "${SKIP_TESTS:-0}" != 1 ]; then
  # The GPU tests fail (instead of skipping) when the adapter is missing.
  step parity "$STEP_TIMEOUT" env ACTIONSPOT_TEST_ADAPTER="$ADAPTER" ACTIONSPOT_REQUIRE_GPU=1 \
    cargo test --release --test backends --test shaders -- --nocapture gpu shader
fi
step kernels "$STEP_TIMEOUT" "$BIN" bench --backend "$BACKEND" --size "$SIZE" --json
step extract_short "$STEP_TIMEOUT" "$BIN" bench --extraction --backend "$BACKEND" \
  --samples "$SHORT" --json
step extract_long "$STEP_TIMEOUT" "$BIN" bench --extraction --backend "$BACKEND" \
  --samples "$LONG" --no-cpu --json

echo
echo "== summary ($ADAPTER adapter, size $SIZE)"
printf '  %s\n' "${STATUS[@]}"
if [ -f "$OUT/parity.out" ]; then
  cat "$OUT/parity.err" "$OUT/parity.out" | \
    grep -E "GPU tests run on|worst PHMM|^test result" | sed 's/^/  /' || true
fi
python3 - "$OUT" <<'PY' || failed=1
import json, os, sys

out = sys.argv[1]
bad = 0

def load(name):
    """The JSON document a step printed on stdout, or None."""
    try:
        return json.load(open(os.path.join(out, name + ".out")))
    except (OSError, ValueError):
        return None

r = load("kernels")
if r is None:
    print("kernels: no result")
    bad = 1
else:
    g = r.get("gpu")
    if g is None:
        print("kernels: ran without a GPU")
        bad = 1
    else:
        a = g["adapter"]
        print(f"card:   {a['name']} ({a['backend']}, {a['device_type']}, driver {a['driver']}); "
              f"device + pipelines {g['setup_s'] * 1e3:.1f} ms")
    print(f"cpu:    {r['cpu']}")
    rows = r["rows"]
    cpu = {(x["kernel"], x["case"]): x for x in rows if not x["backend"].startswith("gpu")}
    hdr = (f"{'kernel':<13} {'case':<42} {'cpu /s':>10} {'gpu /s':>10} {'gpu kern /s':>11} "
           f"{'gpu/cpu':>8} {'check':>6}")
    print("PHMM forward: state-sample updates/s; PSM search: subsequences/s (kernel: GPU time only)")
    print(hdr)
    print("-" * len(hdr))
    for x in rows:
        if not x["backend"].startswith("gpu"):
            continue
        c = cpu[(x["kernel"], x["case"])]
        ok = "ok" if x.get("matches_cpu") else "DIFF"
        bad |= ok != "ok"
        print(f"{x['kernel']:<13} {x['case']:<42} {c['throughput']:>10.3e} {x['throughput']:>10.3e} "
              f"{x['kernel_throughput']:>11.3e} {x['ratio_vs_cpu']:>7.2f}x {ok:>6}")

for name, what in [("extract_short", "extraction, short observation"),
                   ("extract_long", "extraction, long observation (GPU only)")]:
    r = load(name)
    if r is None:
        print(f"{what}: no result")
        bad = 1
        continue
    rows = r["extraction"]
    first = rows[0]
    hours = first["samples"] / 30 / 3600
    print(f"{what}: {first['samples']} samples ({hours:.2f} h at 30 Hz), {first['models']} models, "
          f"{first['state_sample_updates']:.3e} state-sample updates")
    print(f"  {'backend':<44} {'psm':>7} {'pool':>7} {'rescore':>8} {'refine':>7} "
          f"{'decode':>7} {'total s':>8} {'phmm upd/s':>10}")
    for x in rows:
        phmm = x["phmm_rescoring_s"] + x["refinement_s"]
        rate = x["state_sample_updates"] / phmm if phmm > 0 else float("nan")
        print(f"  {x['backend'][:44]:<44} {x['psm_pass_s']:>7.2f} {x['pool_building_s']:>7.2f} "
              f"{x['phmm_rescoring_s']:>8.2f} {x['refinement_s']:>7.2f} {x['decoding_s']:>7.2f} "
              f"{x['total_s']:>8.2f} {rate:>10.3e}")
sys.exit(1 if bad else 0)
PY
if [ "$failed" -ne 0 ]; then
  echo "gpu-check: some step failed or ran out of time (see above)" >&2
  exit 1
fi
echo "gpu-check: all steps ok"
