"""The adaptive law on a Franka arm: the controller of ``rac simulate`` built at the measured start,
run by :class:`rac.hw.franka.FrankaArm`, and its ``metrics.json`` block (behind ``rac franka``).

:func:`franka_metrics` is :func:`rac.experiments.arm.arm_metrics` (``e_rms_last_5s`` over the
last ``e_rms_window_s`` s, as ``rac simulate`` names it) plus the loop figures of
:class:`rac.hw.franka.LoopStats` (``loop_period_mean_s``, ``loop_period_p99_s``,
``loop_period_max_s``, ``command_success_rate``, the client's ``loop_iteration_*_s``).
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..io import atomic_write_text, make_output_dir
from ..sim import SimulationResult
from .arm import ArmConfig, _json_default, arm_metrics, build
from .metrics import METRICS_FORMAT, RMS_WINDOW


def franka_controller(cfg: ArmConfig, q0: np.ndarray):
    """(controller, extras) of ``cfg`` started at the measured ``q0`` (7,), sampled at the robot's 1 kHz."""
    cfg = replace(cfg, q0=tuple(float(v) for v in q0), rate=1000.0, plant="pinocchio", torque_limits=False,
                  torque_rate_limit=None)
    ctrl, _plant, _q0, extras = build(cfg)
    return ctrl, extras


def franka_metrics(res: SimulationResult, window: float = RMS_WINDOW) -> dict:
    """The metrics block of a run on the arm (see the module docstring)."""
    block = arm_metrics(res, window) if len(res) > 1 else {}
    for k in ("integrator_steps", "lyapunov_initial", "lyapunov_final", "lyapunov_increase_max", "theta_true"):
        block.pop(k, None)
    block.update(res.info.get("loop", {}))
    block["t_final"] = float(res.t[-1]) if len(res) else 0.0
    return block


def save_franka_run(out: str | Path, config: dict, res: SimulationResult, failure: Exception | None = None) -> Path:
    """Write ``out/run.npz`` and ``out/metrics.json`` (``complete`` false with the reason on a stop)."""
    out = make_output_dir(out, "out")
    res.save(out / "run.npz")
    complete = failure is None and bool(res.info.get("complete"))
    doc = {"format": METRICS_FORMAT, "complete": complete, "config": config,
           "setup": {k: res.info.get(k) for k in ("host", "gravity", "overrun_s", "command", "model_check", "robot",
                                                   "flange")},
           "experiments": {"franka": franka_metrics(res)}}
    if not complete:
        doc["reason"] = str(failure) if failure is not None else res.info.get("reason")
    atomic_write_text(out / "metrics.json", json.dumps(doc, indent=2, default=_json_default) + "\n")
    return out
