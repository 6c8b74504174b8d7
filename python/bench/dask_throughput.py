"""Recordings per second of actionspot.dask.extract_many on a LocalCluster of 1 and 2 worker
processes (one thread each, the engine's rayon pool at 1 thread per worker, so the scale-out
is the workers' and not rayon's).

    python python/bench/dask_throughput.py [--reps 3] [--method combined] [--phmm-states 12]
                                           [--per-task 4]

Models: trained once on the shipped data/ (all five tasks, 15 models) with the given PHMM
size; the workload: the first `--per-task` recordings of every task, each extracted with every
model.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ["RAYON_NUM_THREADS"] = "1"  # inherited by the worker processes

import actionspot as asp  # noqa: E402
from actionspot.dask import extract_many  # noqa: E402
from distributed import Client, LocalCluster  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--method", default="combined")
    ap.add_argument("--phmm-states", type=int, default=12)
    ap.add_argument("--per-task", type=int, default=4)
    a = ap.parse_args()
    tasks = sorted(p for p in (ROOT / "data").iterdir() if p.is_dir())
    paths = [r for t in tasks for r in sorted(t.glob("*.csv"))[: a.per_task]]
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        models = asp.train(ROOT / "data", phmm_states=a.phmm_states)
        asp.save_models(models, d)
        print(f"trained {len(models)} models in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        for workers in (1, 2):
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cl, Client(cl) as c:
                extract_many(paths[:2], d, client=c, method=a.method)  # warm-up: imports
                best = float("inf")
                for _ in range(a.reps):
                    t = time.perf_counter()
                    batch = extract_many(paths, d, client=c, method=a.method)
                    assert batch.ok, batch.failures
                    rows = batch.rows
                    best = min(best, time.perf_counter() - t)
                print(f"{workers} worker(s): {len(paths)} recordings, {len(rows)} detections, "
                      f"best of {a.reps}: {best:.2f} s = {len(paths) / best:.1f} recordings/s")


if __name__ == "__main__":
    main()
