"""What typing an extra grid axis costs: every value of ``-m KEY=A,B,...``
set on one composed config (``sweep.compose.load_each``, what the CLI does)
against one whole Hydra compose per value (``load`` per value, what it did),
in the same run. Both give equal configs (checked here, and in
tests/test_sweep_config.py).

    python bench/bench_axis_typing.py [--values 8] [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sweep.compose import load, load_each  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--values", type=int, default=8, help="values of the axis (snn.decay = 0.05, 0.10, ...)")
    ap.add_argument("--repeats", type=int, default=3, help="timings of each way; the fastest is kept")
    args = ap.parse_args()
    if not 1 <= args.values <= 19 or args.repeats < 1:
        ap.exit(2, "--values: 1 to 19 (decays below 1); --repeats: >= 1\n")
    base, key = ["+experiment=smoke"], "snn.decay"
    values = [f"{0.05 * (i + 1):.2f}" for i in range(args.values)]
    print(f"load(1m) {os.getloadavg()[0]:.2f}; -m {key}={','.join(values)} on {' '.join(base)}")
    best = {"composed once (load_each)": float("inf"), "composed per value (load)": float("inf")}
    for _ in range(args.repeats):
        t0 = time.process_time()
        once = load_each(base, key, values)
        t1 = time.process_time()
        each = [load([*base, f"{key}={v}"]) for v in values]
        t2 = time.process_time()
        assert once == each, "load_each and load disagree"
        best["composed once (load_each)"] = min(best["composed once (load_each)"], t1 - t0)
        best["composed per value (load)"] = min(best["composed per value (load)"], t2 - t1)
    print("\n| way | CPU s (best of %d) |\n|---|---:|" % args.repeats)
    for name, secs in best.items():
        print(f"| {name} | {secs:.3f} |")
    print(f"\nratio per value over once, {args.values} values: "
          f"{best['composed per value (load)'] / best['composed once (load_each)']:.2f}x")
    print(f"load(1m) at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
