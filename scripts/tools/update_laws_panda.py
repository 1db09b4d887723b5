"""The Panda figures of docs/update-laws.md: identification on the MuJoCo plant with the extra columns.

Panda, position task at panda_hand_tcp, the README's 0.1 m circle (period 4 s), MuJoCo plant at
1 kHz with armature 0.1 kg m², damping 0.5 N m s/rad, Coulomb friction 0.05 N m and a 1 kg payload
the model does not have, θ̂(0) = 0, the regressor [Y_RBD | armature | viscous | coulomb] on its base
set, the implicit update. Prints per law the base-parameter error ‖θ̂ - θ‖/‖θ‖ at 5, 10, 20 s, the
first time it stays below 10 %, and the RMS tracking error over the last 5 s.
Usage: ``python scripts/tools/update_laws_panda.py [--duration 20] [--laws gradient,composite]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rac.experiments.arm import ArmConfig, build, execute


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--laws", default="gradient,composite,concurrent")
    ap.add_argument("--kp", type=float, default=1.0)
    ap.add_argument("--kc", type=float, default=1.0)
    ap.add_argument("--stack", type=int, default=30)
    ap.add_argument("--noise", type=float, default=0.0, help="white noise on q̇, rad/s (not used yet)")
    args = ap.parse_args()
    for law in args.laws.split(","):
        cfg = ArmConfig("panda", plant="mujoco", rate=1000.0, armature=0.1, damping=0.5, friction=0.05, payload=1.0,
                        theta_scale=0.0, duration=args.duration, law=law, update="implicit",
                        law_k_p=args.kp, law_k_c=args.kc, law_stack=args.stack,
                        columns=("armature", "viscous", "coulomb")).resolved()
        ctrl, plant, q0, extras = build(cfg)
        wall = time.perf_counter()
        run = execute(cfg, ctrl, plant, q0, extras)
        wall = time.perf_counter() - wall
        res, m = run.result, run.metrics
        theta = np.asarray(m["theta_true"])
        th = res.theta_hat[:, :ctrl.n_params]
        rel = np.linalg.norm(th - theta, axis=1) / np.linalg.norm(theta)
        at = {T: float(rel[min(int(round(T * 1000)), len(rel) - 1)]) for T in (5.0, 10.0, args.duration)}
        above = np.flatnonzero(rel > 0.10)
        t10 = 0.0 if not above.size else (float(res.t[above[-1] + 1]) if above[-1] + 1 < len(rel) else None)
        print(f"{law:11s} p = {ctrl.n_params}  rel err at 5/10/{args.duration:g} s = "
              + "/".join(f"{v:.4f}" for v in at.values())
              + f"  below 10% from t = {t10}  max comp err = {m['theta_rel_error_max_component_final']:.3g}  "
              f"RMS|e| last 5 s = {m['e_rms_last_5s']:.3e} m  ({wall:.0f} s wall)", flush=True)


if __name__ == "__main__":
    main()
