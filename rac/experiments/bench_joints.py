"""Benchmark: the controller step against ``rnea`` on generated serial chains of n = 4 … 30 joints.

``rac bench --joints`` prints one row per n: one Pinocchio ``rnea`` call, the Python step, the
native step on its fixed-size path (n <= :data:`rac._native.FIXED_MAX_JOINTS`) and on its
dynamic-size path (every n), in µs and in multiples of that ``rnea`` call, the same columns as
``rac bench``'s controller table. The chains are :func:`rac.robot.chains.serial_chain` (seeded),
the controller the benchmark's circle-tracking one with the standard parameters (10 n).
Prints figures and returns them; asserts nothing.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin

from ..controllers import AdaptiveController
from ..controllers.adaptive import native_available
from ..errors import EffortLimitWarning
from ..robot.chains import END_FRAME, chain_configuration, serial_chain
from ..robot.regressor import PinocchioRegressor
from ..task.objectives import Quadratic
from ..task.tasks import Position
from ..task.trajectories import Circle

#: the joint counts of the sweep
JOINTS = tuple(range(4, 31))


def _controller(robot, q0, backend: str) -> AdaptiveController:
    task = Position(robot, END_FRAME)
    x0 = task.value(q0)
    reg = PinocchioRegressor(robot, base=False)  # base parameters of a 30-joint chain take seconds to find
    return AdaptiveController(task, Circle(center=tuple(x0 - [0.1, 0.0, 0.0]), radius=0.1, period=4.0), reg,
                              K_r=20.0, Gamma_inv=1.0, gamma=10.0, lam=-1.0, objective=Quadratic(q0, 1.0),
                              theta_hat0=reg.parameters_of(robot), backend=backend)


def _backends(ctrl: AdaptiveController) -> tuple:
    """(the fixed-size native backend or None, the dynamic-size one or None) of a native controller."""
    from ..controllers.adaptive import native

    if ctrl.backend != "native":
        return None, None
    dyn, _ = native.build(ctrl, dynamic_size=True)
    auto, _ = native.build(ctrl)  # the fixed-size path where n allows it
    return (None if auto is None or auto.core.dynamic_size else auto), dyn


def run(joints=JOINTS, repeat: int = 2000, time_us=None, rounds: int = 3) -> dict:
    """Time and print the sweep; returns ``{n: {"rnea_us", "step_python_us", "step_native_us",
    "step_native_dynamic_us", ... "_ratio"}}`` (None where a path does not run)."""
    from .bench import _time_us

    time_us = time_us or _time_us
    rng = np.random.default_rng(0)
    cases = []
    for n in joints:
        robot, q0 = serial_chain(n), chain_configuration(n)
        py = _controller(robot, q0, "python")
        nat = _controller(robot, q0, "native") if native_available() else None
        fixed, dyn = _backends(nat) if nat is not None else (None, None)
        cases.append((n, robot, py, nat, fixed, dyn, q0 + 0.05 * rng.standard_normal(n), 0.1 * rng.standard_normal(n)))
    figs: dict = {n: {} for n in joints}
    for _ in range(rounds):  # every n once per round, the best of the rounds (a load spike hits one round)
        for n, robot, py, nat, fixed, dyn, q, qd in cases:
            z = np.zeros(n)
            model, data = robot.model, robot.data
            fig = {"rnea_us": time_us(lambda: pin.rnea(model, data, q, qd, z), repeat * 5)}
            # the native paths through their backend's step (what ctrl.step calls), each path on its own core
            paths = (("step_python_us", py, py.step), ("step_native_us", nat, None if fixed is None else fixed.step),
                     ("step_native_dynamic_us", nat, None if dyn is None else dyn.step))
            for key, ctrl, path in paths:
                if ctrl is None or (path is None and ctrl is not py):
                    fig[key] = None
                    continue
                th = ctrl.theta_hat0.copy()

                def step(ctrl=ctrl, th=th, path=path):
                    ctrl.theta_hat = th
                    if ctrl is py:
                        path(0.1, q, qd, 1e-3)
                    else:
                        path(ctrl, 0.1, q, qd, 1e-3)

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", EffortLimitWarning)
                    fig[key] = time_us(step, max(repeat // (5 if ctrl is py else 1), 50))
            for k, v in fig.items():
                old = figs[n].get(k)
                figs[n][k] = v if old is None or v is None else min(old, v)
    print(f"the controller step on serial chains (rac.robot.chains, standard parameters p = 10 n; best of {rounds}):")
    print(f"{'n':>4s} {'rnea':>7s} {'step (Python)':>16s} {'step (native, fixed)':>21s} "
          f"{'step (native, dynamic)':>23s}")
    print(f"{'':4s} {'us':>7s} {'us':>8s} {'x rnea':>7s} {'us':>13s} {'x rnea':>7s} {'us':>15s} {'x rnea':>7s}")
    for n in joints:
        f = figs[n]
        r = f["rnea_us"]
        cells = []
        for key, width in (("step_python_us", 8), ("step_native_us", 13), ("step_native_dynamic_us", 15)):
            v = f[key]
            f[key.replace("_us", "_ratio")] = None if v is None else v / r
            cells.append(f"{'n/a':>{width}s} {'':>7s}" if v is None else f"{v:{width}.2f} {v / r:7.1f}")
        print(f"{n:4d} {r:7.2f} " + " ".join(cells))
    return figs
