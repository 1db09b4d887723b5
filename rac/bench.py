"""Benchmark: cost of one controller evaluation, against Pinocchio's RNEA, and the
simulator's real-time factor on the paper's run. Prints figures; asserts nothing.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pinocchio as pin

from .controllers import AdaptiveController
from .errors import EffortLimitWarning
from .objectives import Quadratic
from .regressor import PinocchioRegressor
from .robot import load_robot
from .tasks import Position
from .trajectories import Circle


def _time_us(f, repeat: int) -> float:
    """Best of 5 batches, µs per call."""
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            f()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best * 1e6


def _panda_controller():
    robot = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    task = Position(robot, "panda_hand_tcp")
    x0 = task.value(q0)
    traj = Circle(center=tuple(x0 - np.array([0.1, 0.0, 0.0])), radius=0.1, period=4.0)
    reg = PinocchioRegressor(robot)
    ctrl = AdaptiveController(task, traj, reg, K_r=20.0, Gamma_inv=1.0, gamma=10.0, lam=-1.0,
                              objective=Quadratic(q0, 1.0), theta_hat0=reg.parameters_of(robot))
    return robot, ctrl, q0


def run(repeat: int = 2000, sim: bool = True, progress=None) -> dict:
    """Measure and print; returns the figures. ``progress``: a :class:`rac.progress.Progress` or None."""
    from .experiments.paper import PaperConfig, build_adaptive, run_adaptive

    rng = np.random.default_rng(0)
    out = {}
    rows = []
    checks = []
    ctrl_rpr, _, q0 = build_adaptive(PaperConfig())
    panda, ctrl_panda, qp = _panda_controller()
    for name, ctrl, q in (("rpr (planar task, closed-form Y)", ctrl_rpr, q0),
                          ("panda (7 joints, 3-D position, base Y)", ctrl_panda, qp)):
        robot = ctrl.robot
        if progress is not None:
            progress.note(f"timing {name.split()[0]} evaluate, step and rnea ...")
        qd = 0.1 * rng.standard_normal(robot.nq)
        th = ctrl.theta_hat0.copy()
        t_eval = _time_us(lambda: ctrl.evaluate(0.1, q, qd, th), repeat)
        with warnings.catch_warnings():  # θ̂ drifts over thousands of steps at one state: not a loop
            warnings.simplefilter("ignore", EffortLimitWarning)
            t_step = _time_us(lambda: ctrl.step(0.1, q, qd, 1e-3), repeat)
        tau = np.zeros(robot.nq)
        t_rnea = _time_us(lambda: pin.rnea(robot.model, robot.data, q, qd, tau), repeat * 5)
        rows.append((name, t_eval, t_step, t_rnea))
        o = ctrl.evaluate(0.1, q, qd, th)
        t_in = _time_us(lambda: ctrl._check_inputs(0.1, q, qd, th), repeat)
        t_out = _time_us(lambda: ctrl._check_output(0.1, q, qd, th, o), repeat)
        checks.append((name, t_in, t_out))
        out[name.split()[0]] = {"evaluate_us": t_eval, "step_us": t_step, "rnea_us": t_rnea,
                                "ratio_step_to_rnea": t_step / t_rnea, "input_checks_us": t_in,
                                "output_checks_us": t_out}
    print(f"{'controller':40s} {'evaluate':>10s} {'step':>10s} {'rnea':>8s} {'step/rnea':>10s}")
    for name, te, ts, tr in rows:
        print(f"{name:40s} {te:8.1f}us {ts:8.1f}us {tr:6.2f}us {ts / tr:10.1f}")
    for name, ti, to in checks:
        print(f"  of which argument checks, {name.split()[0]}: inputs {ti:.2f}us, outputs {to:.2f}us")
    if sim:
        cfg = PaperConfig()
        t0 = time.perf_counter()
        if progress is not None:
            progress.duration, progress.label = cfg.duration, "bench: paper run (section 6.6)"
        res = run_adaptive(cfg, on_sample=progress)
        if progress is not None:
            progress.close()
        wall = time.perf_counter() - t0
        out["paper_run"] = {"simulated_s": cfg.duration, "wall_s": wall, "real_time_factor": cfg.duration / wall,
                            "steps": res.info["steps_accepted"], "rhs_evaluations": res.info["rhs_evaluations"]}
        print(f"paper run (section 6.6, {cfg.method} rtol {cfg.rtol:g}): {cfg.duration:.1f} s simulated in {wall:.1f} s "
              f"wall, real-time factor {cfg.duration / wall:.2f}, {res.info['steps_accepted']} steps, "
              f"{res.info['rhs_evaluations']} RHS evaluations")
    return out


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="rac bench", description=__doc__)
    ap.add_argument("--repeat", type=int, default=2000, help="calls per timing batch")
    ap.add_argument("--no-sim", action="store_true", help="skip the paper run")
    a = ap.parse_args(argv)
    run(a.repeat, sim=not a.no_sim)
    return 0
