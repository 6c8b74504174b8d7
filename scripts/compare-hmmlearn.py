#!/usr/bin/env python3
"""PHMM forward throughput: actionspot's CPU backend against hmmlearn, one run, one table.

The shape is the benchmark's (crates/actionspot/benches/phmm.rs, `actionspot bench`): a 50-state left-to-right
model (band 1) with full 3x3 covariances, 1,000 windows of 100-300 samples. hmmlearn scores each
window with `GaussianHMM.score` (the forward algorithm; one call over all windows via `lengths`) in both of its implementations,
"scaling" and "log", on windows sampled from the model (hmmlearn's scaling forward fails with
underflow on a wandering trajectory); the means are fixed per model (hmmlearn has no parametric
mean), which only makes its work smaller. actionspot's figure is the `phmm_forward` row of
`actionspot bench --backend cpu --json` (same shape, its own seeded windows, all threads).
Throughput is state-sample updates per second (states x samples summed over windows).

    scripts/compare-hmmlearn.py [--windows 1000] [--binary target/release/actionspot]

Without hmmlearn (pip install hmmlearn) it says so and exits 0.
"""
import argparse
import json
import os
import subprocess
import sys
import time

# One BLAS thread unless the caller says otherwise: hmmlearn's forward is single-threaded, and
# OpenBLAS's spinning worker threads on a loaded machine made each 3x3 triangular solve of its
# emission step take ~17 ms (50x slower than one thread; the 2.7e4/s once measured here).
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

try:
    import hmmlearn
    import numpy as np
    from hmmlearn.hmm import GaussianHMM
except ImportError as e:  # pragma: no cover - depends on the host
    print(f"compare-hmmlearn: skipped, hmmlearn/numpy not installed ({e}); pip install hmmlearn")
    sys.exit(0)

STATES = 50


def model(seed):
    rng = np.random.default_rng(seed)
    s = STATES
    trans = np.zeros((s, s))
    for i in range(s):
        if i + 1 < s:
            trans[i, i], trans[i, i + 1] = 0.9, 0.1
        else:
            trans[i, i] = 1.0
    start = np.zeros(s)
    start[0] = 1.0
    f = np.arange(s) / s - 0.5
    means = np.stack([0.3 * f, 0.1 * f * f, 0.8 + 0.05 * np.sin(3 * f)], axis=1)
    covs = []
    for _ in range(s):
        s2 = (0.01 + 0.01 * rng.uniform()) ** 2
        covs.append(np.array([[s2, 0.3 * s2, 0], [0.3 * s2, s2, 0.1 * s2], [0, 0.1 * s2, 1.5 * s2]]))
    for impl in ("scaling", "log"):
        m = GaussianHMM(n_components=s, covariance_type="full", implementation=impl,
                        init_params="", params="")
        m.startprob_, m.transmat_, m.means_, m.covars_ = start, trans, means, np.array(covs)
        yield impl, m


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=1000)
    ap.add_argument("--binary", default=os.path.join(os.path.dirname(__file__), "..",
                                                     "target", "release", "actionspot"))
    a = ap.parse_args()
    rng = np.random.default_rng(5)
    lens = rng.integers(100, 301, a.windows)
    updates = int(lens.sum()) * STATES
    rows = []
    wins = None
    for impl, m in model(3):
        if wins is None:
            # Windows drawn from the model itself, so neither implementation underflows.
            wins = [m.sample(int(n), random_state=int(rng.integers(1 << 31)))[0] for n in lens]
            cat = np.concatenate(wins)
        # One call over all windows (`lengths`): hmmlearn's per-call overhead is amortised, as
        # a user scoring many windows would do; the result is the sum over windows.
        t0 = time.perf_counter()
        m.score(cat, lengths=[len(x) for x in wins])
        dt = time.perf_counter() - t0
        rows.append((f"hmmlearn {impl}", updates / dt))
    try:
        out = subprocess.run([a.binary, "bench", "--backend", "cpu", "--json"], check=True,
                             capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"compare-hmmlearn: cannot run {a.binary} ({e}); cargo build --release first")
        sys.exit(2)
    ours = [r for r in json.loads(out)["rows"]
            if r["kernel"] == "phmm_forward" and r["backend"].startswith("cpu")]
    best = max(ours, key=lambda r: r["elements"])
    rows.insert(0, (f"actionspot {best['backend']} ({best['case']})", best["throughput"]))
    print(f"PHMM forward, {STATES} states, full covariance, windows of 100-300 samples; "
          f"hmmlearn {hmmlearn.__version__}, BLAS threads {os.environ['OPENBLAS_NUM_THREADS']}")
    print(f"{'implementation':<48} {'updates/s':>12} {'actionspot x':>13}")
    for name, thr in rows:
        print(f"{name:<48} {thr:>12.3e} {rows[0][1] / thr:>13.1f}")


if __name__ == "__main__":
    main()
