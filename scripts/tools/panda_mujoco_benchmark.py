#!/usr/bin/env python
"""Benchmark: Panda at 1 kHz on the MuJoCo plant with an unknown 1 kg payload.

The plant has what the controller's URDF model does not: rotor armature 0.1 kg m²,
joint damping 0.5 N m s/rad, Coulomb friction 0.05 N m and 1 kg at the hand. The hand
tracks a circle of radius 0.1 m in 4 s for 10 s; the figure is the RMS of |e| over the
last 5 s, for

* non-adaptive (θ̂ frozen at the URDF's values),
* adaptive from the nominal θ̂(0) (the URDF's values) and from θ̂(0) = 0,

each with the paper's w_t capped at rac.safe_w_max for the 1 ms period (the explicit
sampled update), and, where this rac has it, with the implicit update
(AdaptiveController(update="implicit")) and the paper's w_t uncapped.

    python scripts/tools/panda_mujoco_benchmark.py            # ~1 min
    python scripts/tools/panda_mujoco_benchmark.py --duration 4   # shorter
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from rac.experiments.arm import ArmConfig, run_arm

BASE = ArmConfig(robot="panda", plant="mujoco", rate=1000.0, payload=1.0, armature=0.1, damping=0.5, friction=0.05,
                 path="circle", radius=0.1, period=4.0, duration=10.0)


def has_implicit_update() -> bool:
    """True when this rac's AdaptiveController offers update='implicit'."""
    import inspect

    from rac.controllers import AdaptiveController

    return "update" in inspect.signature(AdaptiveController).parameters


def cases(base: ArmConfig) -> dict:
    rows = {
        "non-adaptive": replace(base, adapt=False, theta_scale=1.0),
        "adaptive, nominal theta_hat(0), safe_w_max cap": replace(base, theta_scale=1.0),
        "adaptive, theta_hat(0) = 0, safe_w_max cap": replace(base, theta_scale=0.0),
    }
    if has_implicit_update():
        rows["adaptive, nominal theta_hat(0), implicit update"] = replace(base, theta_scale=1.0, update="implicit")
        rows["adaptive, theta_hat(0) = 0, implicit update"] = replace(base, theta_scale=0.0, update="implicit")
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated time, s (default 10)")
    a = ap.parse_args(argv)
    base = replace(BASE, duration=a.duration)
    rows = {}
    print(f"Panda, MuJoCo plant, 1 kHz, {a.duration:g} s; RMS |e| over the last 5 s")
    for name, cfg in cases(base).items():
        t0 = time.perf_counter()
        run = run_arm(cfg)
        m = run.metrics
        status = f"DIVERGED at {m['diverged']['t']:.3f} s" if "diverged" in m else ""
        rows[name] = m.get("e_rms_last_5s")
        w = run.extras["w_max"]
        cap = "no cap" if w is None else f"w_max {w:.3g}"
        print(f"  {name:<50s} {m['e_rms_last_5s'] * 1e3:9.3g} mm  ({cap}, {time.perf_counter() - t0:.1f} s) {status}")
    return rows


if __name__ == "__main__":
    main()
