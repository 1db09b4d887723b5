#!/usr/bin/env python
"""A UR5 (6 joints) tracking a 3-D position path: 3 degrees of redundancy.

The null-space term keeps the joints near their start (the quadratic H) while the
tool flange follows a minimum-jerk move and back. The plant carries 2 kg at the
flange, unknown to the controller; the loop runs at 1 kHz with torques saturated at
the URDF effort limits (never reached here: the report says so).

A 6-D pose task on a UR5 has no redundancy (m = n = 6) and is refused: see the end.

    python scripts/ur5_example.py
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from rac.errors import NotRedundantError
from rac.experiments.arm import ArmConfig, run_arm

CONFIG = ArmConfig(robot="ur5", path="minjerk", displacement=(0.0, 0.15, 0.1), move_time=2.0, duration=4.0,
                   payload=2.0, rate=1000.0, torque_limits=True, theta_scale=1.0)


def run(duration: float = 4.0, verbose: bool = True) -> dict:
    r = run_arm(replace(CONFIG, duration=duration))
    res, m = r.result, r.metrics
    moved = res.x[-1] - res.x[0]
    out = {"e_max": m["e_max"], "e_final": m["e_final"], "moved": moved.tolist(),
           "effort_fraction": max(m["limits"]["effort"]["fraction"]), "diverged": r.failure is not None}
    if verbose:
        print(f"UR5 at 1 kHz, 2 kg unknown payload: max |e| {m['e_max'] * 1e3:.2f} mm, final "
              f"{m['e_final'] * 1e3:.3f} mm; the flange moved {np.round(moved, 4)} m; "
              f"samples over an effort limit: {out['effort_fraction']:.0%}")
        try:
            run_arm(replace(CONFIG, task="pose"))
        except NotRedundantError as exc:
            print(f"6-D pose task: refused ({exc})")
    return out


if __name__ == "__main__":
    run()
