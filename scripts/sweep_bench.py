"""Sweep scaling and per-point overhead on this machine (figures for docs/experiment-files.md).

A 40-point sweep of examples/panda_mujoco.toml (random payloads and theta_hat(0) scales, a
10 s run each by default: at 1 kHz with the native step a 0.5 s point runs in ~20 ms, and such a
sweep measures Dask's per-task cost, not the sweep) on a LocalCluster of 1 worker, then of 2
workers, then in this process:

* scaling: compute time (cluster up -> last row) with 2 workers / with 1;
* overhead per point: (compute time with 1 worker - the sum of the runs' own wall times) / points,
  i.e. what Dask, the set-up of the point (model cache, plant, controller) and the table cost.

Run: python scripts/sweep_bench.py [--points 40] [--duration 10]; prints the figures and the load.
The three sweeps run one after the other: on a shared machine whose speed drifts, the ratio
moves with it (compare the workers=0 line of two runs).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from dataclasses import replace
from pathlib import Path

from rac.experiments import files
from rac.experiments import sweep as S

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=40)
    ap.add_argument("--duration", type=float, default=10.0)
    a = ap.parse_args()
    base = replace(files.load(ROOT / "examples" / "panda_mujoco.toml"), duration=a.duration)
    sw = S.make_sweep([], [f"payload=U(0,2)x{a.points}", f"theta_scale=U(0,1.2)x{a.points}"], seed=1)
    res = {}
    for workers in (1, 2, 0):
        with tempfile.TemporaryDirectory() as d:
            run = S.run_sweep(base, sw, d, workers=workers)
        runs = sum(r["wall_time_s"] for r in run.rows)
        pts = sum(r["point_time_s"] for r in run.rows)
        res[workers] = run
        print(f"workers={workers}: start {run.extras['startup_s']:.2f} s, compute {run.extras['compute_s']:.2f} s; "
              f"sum of runs {runs:.2f} s, sum of points {pts:.2f} s; "
              f"{sum(r['status'] == 'ok' for r in run.rows)}/{len(run.rows)} ok", flush=True)
    c1, c2 = res[1].extras["compute_s"], res[2].extras["compute_s"]
    runs1 = sum(r["wall_time_s"] for r in res[1].rows)
    setup1 = sum(r["point_time_s"] - r["wall_time_s"] for r in res[1].rows)
    n = len(res[1].rows)
    print(f"scaling: 2 workers / 1 worker = {c2 / c1:.3f} (compute time)")
    import numpy as np

    med = np.median([r["point_time_s"] - r["wall_time_s"] for r in res[1].rows])
    print(f"overhead per point (1 worker): {(c1 - runs1) / n:.3f} s in all (compute time - sum of runs), of which "
          f"set-up in the worker {setup1 / n:.3f} s on average (the first point loads the model), {med:.3f} s median")
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
