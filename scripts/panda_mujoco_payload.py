#!/usr/bin/env python
"""Panda on the MuJoCo plant with an unknown 1 kg payload: adaptive versus non-adaptive.

MuJoCo plays the arm (its own dynamics, compiled from the same URDF and checked
against Pinocchio's at load time) with 1 kg at the hand, rotor armature, joint
damping and Coulomb friction that the controller's model does not have. The same
1 kHz loop runs twice, with θ̂ adapting and with θ̂ frozen at the URDF's values.

    python scripts/panda_mujoco_payload.py                 # 6 s each, ~10 s wall
    python scripts/panda_mujoco_payload.py --out out/      # also out/{adaptive,fixed}/run.npz, metrics.json
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from rac.experiments.arm import ArmConfig, run_arm

CONFIG = ArmConfig(robot="panda", plant="mujoco", rate=1000.0, payload=1.0, armature=0.1, damping=0.5,
                   friction=0.05, path="circle", radius=0.1, period=4.0, duration=6.0, theta_scale=1.0)


def run(duration: float = 6.0, out: str | None = None, verbose: bool = True) -> dict:
    cfg = replace(CONFIG, duration=duration)
    rows = {}
    for name, c in (("adaptive", cfg), ("fixed", replace(cfg, adapt=False))):
        r = run_arm(c, out=None if out is None else f"{out}/{name}")
        en = np.linalg.norm(r.result.e, axis=1)
        last = r.result.t >= r.result.t[-1] - 2.0
        rows[name] = {"e_max": float(en.max()), "e_rms_last_2s": float(np.sqrt(np.mean(en[last] ** 2))),
                      "tau_max": r.metrics["tau_max"], "diverged": r.failure is not None}
    if verbose:
        print(f"Panda, MuJoCo plant at 1 kHz, unknown 1 kg payload, {duration:g} s")
        print(f"{'':10s} {'max |e| (mm)':>14s} {'RMS |e|, last 2 s (mm)':>24s} {'max |tau| (N m)':>16s}")
        for name, r in rows.items():
            print(f"{name:10s} {r['e_max'] * 1e3:14.3f} {r['e_rms_last_2s'] * 1e3:24.3f} {r['tau_max']:16.2f}")
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--out")
    a = ap.parse_args()
    run(a.duration, a.out)
