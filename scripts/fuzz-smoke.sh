#!/usr/bin/env bash
# Run every cargo-fuzz target for N seconds (default 60) from the seed corpus in fuzz/corpus/,
# one after the other; exit non-zero on the first crash (libFuzzer leaves the input under
# fuzz/artifacts/<target>/). New corpus entries go to a temporary directory, so the repository's
# corpus stays small.
#
#   scripts/fuzz-smoke.sh [SECONDS]
#
# Needs cargo-fuzz (`cargo install cargo-fuzz`) and a nightly toolchain (or RUSTC_BOOTSTRAP=1
# on stable: FUZZ_TOOLCHAIN=stable). Env: FUZZ_TOOLCHAIN (default nightly), SANITIZER (default
# none: the crate is safe Rust, and without ASan the runs are several times faster; set
# SANITIZER=address to use it), CARGO_TARGET_DIR as usual.
set -euo pipefail
cd "$(dirname "$0")/../fuzz"
SECS=${1:-60}
TOOLCHAIN=${FUZZ_TOOLCHAIN:-nightly}
SANITIZER=${SANITIZER:-none}
if [ "$TOOLCHAIN" = stable ]; then
  export RUSTC_BOOTSTRAP=1
  CARGO=(cargo fuzz)
else
  CARGO=(cargo "+$TOOLCHAIN" fuzz)
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for target in recording_csv model_json kit_import; do
  mkdir -p "$work/$target"
  echo "== $target: ${SECS}s" >&2
  "${CARGO[@]}" run -O --sanitizer "$SANITIZER" "$target" "$work/$target" "corpus/$target" -- \
    -max_total_time="$SECS" -rss_limit_mb=2048 -max_len=65536 -timeout=10 2>&1 | tail -n 3
done
echo "fuzz smoke: all targets ran ${SECS}s without a crash" >&2
