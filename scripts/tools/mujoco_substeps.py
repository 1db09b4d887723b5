"""MuJoCo's integrator and sub-stepping against accuracy: the numbers behind MuJoCoPlant's default.

For each (integrator, substeps) choice, the Panda run of ``rac simulate panda --rate 1000
--duration 10 --plant mujoco`` (native step where built) is compared with the same run on a
fine-step reference (RK4, 100 sub-steps per 1 ms period, h = 10 µs): the largest joint error
max |q - q_ref| over the run, the relative change of e_rms, and the cost of one ``mj_step``
sub-step (µs, timed alone on the run's final state). Prints a Markdown table; docs/performance.md
quotes it.

    python scripts/tools/mujoco_substeps.py [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _run(integrator: str, substeps: int, duration: float):
    from rac.experiments.arm import ArmConfig, arm_metrics, build
    from rac.sim import simulate_sampled
    from rac.sim.mujoco_plant import MuJoCoPlant

    cfg = ArmConfig(robot="panda", rate=1000.0, duration=duration, plant="mujoco").resolved()
    ctrl, _, q0, _ = build(cfg)
    plant = MuJoCoPlant(ctrl.robot, substeps=substeps, integrator=integrator)
    res = simulate_sampled(ctrl, plant, q0, duration=duration, dt=1e-3)
    return res, arm_metrics(res), plant


def _mj_step_us(plant, substeps: int, repeat: int = 200) -> float:
    """µs per MuJoCo sub-step at the plant's sub-period (best of 5 batches)."""
    mj, m, d = plant._mj, plant.mj_model, plant.mj_data
    m.opt.timestep = 1e-3 / substeps
    qpos, qvel = d.qpos.copy(), d.qvel.copy()
    d.qfrc_applied[:] = 0.0  # free motion from the run's final state (a held torque would run away)
    best = np.inf
    for _ in range(5):
        d.qpos[:], d.qvel[:] = qpos, qvel
        t0 = time.perf_counter()
        mj.mj_step(m, d, repeat)
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best * 1e6


CHOICES = [(i, s) for i in ("RK4", "Euler", "implicitfast") for s in (1, 2, 5, 10)]


def measure(duration: float = 10.0) -> list[tuple]:
    """(integrator, substeps, µs per sub-step, max |q - q_ref| rad, e_rms relative change) per choice."""
    ref, mref, _ = _run("RK4", 100, duration)
    rows = []
    for integrator, substeps in CHOICES:
        res, m, plant = _run(integrator, substeps, duration)
        err = float(np.abs(res.q - ref.q).max()) if len(res.t) == len(ref.t) else float("nan")
        rows.append((integrator, substeps, _mj_step_us(plant, substeps), err,
                     abs(m["e_rms_last_5s"] / mref["e_rms_last_5s"] - 1.0)))
    return rows


def markdown(rows) -> str:
    lines = ["| integrator | substeps | µs per `mj_step` sub-step | µs per 1 ms period | max \\|q − q_ref\\| "
             "| e_rms, relative change |", "|---|---|---|---|---|---|"]
    for integ, s, us, err, de in rows:
        lines.append(f"| {integ} | {s} | {us:.1f} µs | {us * s:.0f} µs | {err:.1e} rad | {de:.1e} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=10.0)
    a = ap.parse_args(argv)
    print(f"load average at the start: {'%.2f %.2f %.2f' % os.getloadavg()}")
    print(markdown(measure(a.duration)))
    print(f"load average at the end: {'%.2f %.2f %.2f' % os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
