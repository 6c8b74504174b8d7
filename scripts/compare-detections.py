#!/usr/bin/env python3
"""Compare two `actionspot extract --json` outputs: the same detections (task, action, start,
end, in order) and every float field within a relative tolerance.

    scripts/compare-detections.py BEFORE.json AFTER.json [--rel 1e-9]

Prints the count and the largest relative difference; exits 1 when they differ.
"""
import json
import sys


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    rel = float(sys.argv[sys.argv.index("--rel") + 1]) if "--rel" in sys.argv else 1e-9
    if "--rel" in sys.argv:
        args.remove(sys.argv[sys.argv.index("--rel") + 1])
    a, b = (json.load(open(p))["actions"] for p in args[:2])
    key = lambda d: (d.get("task"), d["action"], d["start"], d["end"])
    if [key(x) for x in a] != [key(x) for x in b]:
        ka, kb = set(map(key, a)), set(map(key, b))
        print(f"detections differ: {len(a)} vs {len(b)}; only before {sorted(ka - kb)[:5]}, "
              f"only after {sorted(kb - ka)[:5]}")
        sys.exit(1)
    worst = 0.0
    for x, y in zip(a, b):
        for k, v in x.items():
            if isinstance(v, float):
                w = y[k]
                worst = max(worst, abs(v - w) / max(1.0, abs(v)))
    print(f"{len(a)} identical detections; largest relative difference of a score {worst:.2e}")
    sys.exit(0 if worst <= rel else 1)


if __name__ == "__main__":
    main()
