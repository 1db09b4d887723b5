"""The figures of docs/update-laws.md: the paper's RPR run (section 6.6) with each update law.

Same path, gains as printed, θ̂(0) = 0, the continuous simulator (LSODA, rtol 1e-7), 10 s.
Prints, per law, θ̂(10 s), the largest relative error over the five parameters, the time
from which every parameter stays within 5 %, and the tracking error (max |e|, RMS |e| over
the last 5 s). Usage: ``python scripts/tools/update_laws.py [--duration 10] [--laws a,b]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rac.controllers.update_laws import CompositeLaw, ConcurrentLaw
from rac.experiments.paper import PaperConfig, build_adaptive
from rac.sim import simulate


def laws(filter_rate: float = 10.0, k_p: float = 1.0, k_c: float = 1.0, stack: int = 20) -> dict:
    """The laws compared, with their settings (the docs page states them)."""
    return {
        "gradient": "gradient",
        "composite": CompositeLaw(filter_rate=filter_rate, k_p=k_p),
        "concurrent": ConcurrentLaw(filter_rate=filter_rate, k_p=k_p, k_c=k_c, stack_size=stack, record_every=0.05),
    }


def run(name: str, law, duration: float) -> dict:
    cfg = PaperConfig(duration=duration)
    ctrl, plant, q0 = build_adaptive(cfg, law=law)
    wall = time.perf_counter()
    res = simulate(ctrl, plant, q0, duration=cfg.duration, output_period=cfg.output_period, method=cfg.method,
                   rtol=cfg.rtol, atol=cfg.atol)
    wall = time.perf_counter() - wall
    theta = plant.true_parameters(ctrl.regressor)
    th = res.theta_hat[:, :ctrl.n_params]
    rel = np.abs(th - theta) / np.abs(theta)
    worst = rel.max(axis=1)
    bad = np.flatnonzero(worst > 0.05)
    t5 = 0.0 if not bad.size else (float(res.t[bad[-1] + 1]) if bad[-1] + 1 < len(res.t) else None)
    en = np.linalg.norm(res.e, axis=1)
    last = res.t >= res.t[-1] - 5.0
    return {"law": name, "theta_hat_final": th[-1], "theta": theta, "rel_max_final": float(worst[-1]),
            "rel_norm_final": float(np.linalg.norm(th[-1] - theta) / np.linalg.norm(theta)), "t_within_5pct": t5,
            "e_max": float(en.max()), "t_e_max": float(res.t[int(np.argmax(en))]),
            "e_rms_last_5s": float(np.sqrt(np.mean(en[last] ** 2))), "wall_s": wall}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--laws", default="gradient,composite,concurrent")
    ap.add_argument("--filter-rate", type=float, default=10.0)
    ap.add_argument("--kp", type=float, default=1.0)
    ap.add_argument("--kc", type=float, default=1.0)
    ap.add_argument("--stack", type=int, default=20)
    args = ap.parse_args()
    table = laws(args.filter_rate, args.kp, args.kc, args.stack)
    for name in args.laws.split(","):
        r = run(name, table[name], args.duration)
        print(f"{name:11s} theta_hat(T) = {np.array2string(r['theta_hat_final'], precision=4)}  "
              f"max rel err = {r['rel_max_final']:.4f}  |err|/|theta| = {r['rel_norm_final']:.4f}  "
              f"all within 5% from t = {r['t_within_5pct']}  max|e| = {r['e_max']:.5f} m at {r['t_e_max']:.3f} s  "
              f"RMS|e| last 5 s = {r['e_rms_last_5s']:.3e} m  ({r['wall_s']:.1f} s wall)", flush=True)
    print("theta =", np.array2string(r["theta"], precision=4))


if __name__ == "__main__":
    main()
