"""Benchmark: the controller's ``step`` and ``evaluate`` against one Pinocchio ``rnea`` call,
on the Python and the native path, and the simulator's real-time factor on the paper's run.

Prints figures (best of several batches, the ``rnea`` yardstick measured next to each
controller in the same run) and returns them; asserts nothing. docs/performance.md's
tables come from this output.
"""

from __future__ import annotations

import os
import platform
import time
import warnings
from contextlib import contextmanager

import numpy as np
import pinocchio as pin

from ..controllers import AdaptiveController
from ..controllers.adaptive import native_available, native_unavailable_reason
from ..errors import EffortLimitWarning
from ..robot import load_robot
from ..robot.registry import KNOWN_ROBOTS
from ..robot.regressor import PinocchioRegressor
from ..task.objectives import Quadratic
from ..task.tasks import Pose, Position
from ..task.trajectories import Circle, Fixed


def _time_us(f, repeat: int, batches: int = 7) -> float:
    """Best of ``batches`` batches of ``repeat`` calls, µs per call."""
    best = np.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(repeat):
            f()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return best * 1e6


PANDA = KNOWN_ROBOTS["panda"]
UR5 = KNOWN_ROBOTS["ur5"]
PANDA_Q0 = np.array(PANDA.q0)
UR5_Q0 = np.array(UR5.q0)


def _arm_controller(robot, frame: str, q0: np.ndarray, kind: str, backend: str,
                    update: str = "explicit") -> AdaptiveController:
    """The benchmark's arm controllers: a circle (position) or a fixed pose, 20 N m s/rad, base parameters."""
    if kind == "pose":
        task = Pose(robot, frame)
        M0 = task.value(q0)
        traj = Fixed(pin.SE3(pin.exp3(np.array([0.05, -0.02, 0.03])) @ M0.rotation, M0.translation + 0.02))
    else:
        task = Position(robot, frame)
        x0 = task.value(q0)
        traj = Circle(center=tuple(x0 - np.array([0.1, 0.0, 0.0])), radius=0.1, period=4.0)
    reg = PinocchioRegressor(robot)
    return AdaptiveController(task, traj, reg, K_r=20.0, Gamma_inv=1.0, gamma=10.0, lam=-1.0,
                              objective=Quadratic(q0, 1.0), theta_hat0=reg.parameters_of(robot), backend=backend,
                              update=update)


def _panda_controller(backend: str = "python"):
    """(robot, controller, q0) of the Panda position benchmark (kept for scripts that import it)."""
    robot = load_robot("panda", locked_joints=list(PANDA.locked_joints))
    return robot, _arm_controller(robot, PANDA.frame, PANDA_Q0, "position", backend), PANDA_Q0


def _cases(backend: str):
    """(label, controller, q) for the four benchmark configurations on one backend."""
    from .paper import PaperConfig, build_adaptive

    rpr_ctrl, _, q_rpr = build_adaptive(PaperConfig())
    rpr_ctrl.set_backend(backend)
    panda = load_robot("panda", locked_joints=list(PANDA.locked_joints))
    ur5 = load_robot("ur5")
    return [
        ("rpr (planar task, closed-form Y, 5 parameters)", rpr_ctrl, q_rpr),
        ("panda position (7 joints, 3-D, 43 base parameters)",
         _arm_controller(panda, PANDA.frame, PANDA_Q0, "position", backend), PANDA_Q0),
        ("panda pose (7 joints, 6-D, 43 base parameters)",
         _arm_controller(panda, PANDA.frame, PANDA_Q0, "pose", backend), PANDA_Q0),
        ("ur5 position (6 joints, 3-D)", _arm_controller(ur5, UR5.frame, UR5_Q0, "position", backend), UR5_Q0),
        ("panda position, update=\"implicit\" (as above)",
         _arm_controller(panda, PANDA.frame, PANDA_Q0, "position", backend, update="implicit"), PANDA_Q0),
    ]


def machine() -> str:
    """CPU model, core count, Python and library versions, the load average."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            names = [ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")]
        if names:
            cpu = names[0]
    except OSError:
        pass
    load = ", load average %.2f %.2f %.2f" % os.getloadavg() if hasattr(os, "getloadavg") else ""
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, "
            f"pinocchio {pin.__version__}{load}")


@contextmanager
def _backend(name: str):
    old = os.environ.get("RAC_BACKEND")
    os.environ["RAC_BACKEND"] = name
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("RAC_BACKEND", None)
        else:
            os.environ["RAC_BACKEND"] = old


#: rk4 steps per 1 ms output period in the benchmark: with 1 ms steps the paper's run diverges
#: (at t ≈ 8 s, where w_t ≈ 600 makes the adaptation loop too stiff for the step)
RK4_SUBSTEPS = 2


def _paper_run(method: str | None, backend: str, progress=None) -> dict:
    from ..errors import SimulationDivergedError
    from .paper import PaperConfig, run_adaptive

    cfg = PaperConfig() if method is None else PaperConfig(method=method, substeps=RK4_SUBSTEPS)
    with _backend(backend):
        t0 = time.perf_counter()
        if progress is not None:
            progress.duration, progress.label = cfg.duration, f"bench: paper run ({cfg.method}, {backend})"
        try:
            res = run_adaptive(cfg, on_sample=progress)
        except SimulationDivergedError as exc:
            return {"method": cfg.method, "backend": backend, "diverged": str(exc)}
        wall = time.perf_counter() - t0
    return {"method": cfg.method, "substeps": cfg.substeps if cfg.method == "rk4" else None,
            "backend": backend, "simulated_s": cfg.duration, "wall_s": wall,
            "real_time_factor": cfg.duration / wall, "steps": res.info["steps_accepted"],
            "rhs_evaluations": res.info["rhs_evaluations"],
            "e_final": float(np.linalg.norm(res.e[-1]))}


def _paper_runs(methods, backends, progress, real_time: bool) -> list[dict]:
    """The paper run with each method (None: the default) on each backend, one printed line each."""
    runs = []
    for method in methods:
        for b in backends:
            pr = _paper_run(method, b, progress)
            runs.append(pr)
            if "diverged" in pr:
                print(f"  {pr['method']:6s} {b:7s} {pr['diverged']}")
                continue
            counts = f"({pr['steps']} steps, {pr['rhs_evaluations']} right-hand sides, final |e| {pr['e_final']:.2e} m)"
            if real_time:
                label = pr["method"] if method is None else f"rk4 {1e-3 / RK4_SUBSTEPS * 1e3:g} ms"
                print(f"  {label:10s} {b:7s} wall {pr['wall_s']:6.2f} s  real-time factor "
                      f"{pr['real_time_factor']:6.2f}  {counts}")
            else:
                print(f"  {method:6s} {b:7s} wall {pr['wall_s']:6.2f} s  {counts}")
    return runs


#: timing rounds over all controllers (the best per figure is kept)
ROUNDS = 3


def _measure(ctrl_py, ctrls, backends, q, qd, th, repeat: int) -> dict:
    """µs of one rnea call, evaluate, each backend's step (None where it does not run) and the checks."""
    robot = ctrl_py.robot
    z = np.zeros(robot.nq)
    model, data = robot.model, robot.data
    rnea = lambda: pin.rnea(model, data, q, qd, z)  # noqa: E731
    fig = {"rnea_us": _time_us(rnea, repeat * 5)}
    fig["evaluate_us"] = _time_us(lambda: ctrl_py.evaluate(0.1, q, qd, th), repeat)
    for b, ctrl in zip(backends, ctrls):
        if ctrl.backend != b:
            fig[f"step_{b}_us"] = None
            continue

        def step(ctrl=ctrl):
            ctrl.theta_hat = th
            ctrl.step(0.1, q, qd, 1e-3)

        with warnings.catch_warnings():  # θ̂ is reset each call, but a torque may pass an effort limit
            warnings.simplefilter("ignore", EffortLimitWarning)
            fig[f"step_{b}_us"] = _time_us(step, repeat)
    fig["rnea_us"] = min(fig["rnea_us"], _time_us(rnea, repeat * 5))  # again, after: the best of both
    o = ctrl_py.evaluate(0.1, q, qd, th)
    fig["input_checks_us"] = _time_us(lambda: ctrl_py._check_inputs(0.1, q, qd, th), repeat)
    fig["output_checks_us"] = _time_us(lambda: ctrl_py._check_output(0.1, q, qd, th, o), repeat)
    return fig


def run(repeat: int = 2000, sim: bool = True, progress=None, integrators: bool = False, e2e: bool = True) -> dict:
    """Measure and print; returns the figures (µs, ratios to rnea, real-time factors).

    ``e2e``: also the sampled loop end to end (key ``end_to_end``,
    :func:`rac.experiments.loop_bench.e2e_table`: the real-time factor of the Panda 1 kHz 10 s run on
    each plant with each backend, the driver's overhead per sample, the start-up times).

    ``progress``: a :class:`rac.progress.Progress` or None. ``integrators``: also time the paper's
    run with every method of :data:`rac.sim.integrate.METHODS` (key ``integrators``).
    """
    backends = ["python"] + (["native"] if native_available() else [])
    print(f"machine: {machine()}")
    if not native_available():
        print(f"native step: not available ({native_unavailable_reason()})")
    out: dict = {"machine": machine(), "controllers": {}}
    rng = np.random.default_rng(0)
    rows = []
    per_backend = {b: _cases(b) for b in backends}
    states = [(0.1 * rng.standard_normal(c.robot.nq), c.theta_hat0.copy()) for _, c, _ in per_backend["python"]]
    figs: list[dict] = [{} for _ in per_backend["python"]]
    for _round in range(ROUNDS):  # every controller once per round, the best of the rounds: a load spike
        for i, (label, ctrl_py, q) in enumerate(per_backend["python"]):  # hits one round, not one row
            if progress is not None:
                progress.note(f"timing {label.split()[0]} {label.split()[1]} evaluate, step and rnea "
                              f"(round {_round + 1} of {ROUNDS}) ...")
            fig = _measure(ctrl_py, [per_backend[b][i][1] for b in backends], backends, q, *states[i], repeat)
            for k, v in fig.items():
                old = figs[i].get(k)
                figs[i][k] = v if old is None or v is None else min(old, v)
    for i, (label, ctrl_py, q) in enumerate(per_backend["python"]):
        fig = figs[i]
        for b in backends:
            if fig.get(f"step_{b}_us") is None:
                print(f"  {label}: {b} step not available: {per_backend[b][i][1].backend_reason}")
        r = fig["rnea_us"]
        fig["evaluate_ratio"] = fig["evaluate_us"] / r
        for b in backends:
            if fig.get(f"step_{b}_us") is not None:
                fig[f"step_{b}_ratio"] = fig[f"step_{b}_us"] / r
        out["controllers"][label] = fig
        rows.append((label, fig))
    head = f"{'controller':52s} {'rnea':>7s} {'evaluate':>15s} {'step (Python)':>16s}"
    if "native" in backends:
        head += f" {'step (native)':>16s}"
    print(head)
    print(f"{'':52s} {'us':>7s} {'us':>7s} {'x rnea':>7s} {'us':>8s} {'x rnea':>7s}" +
          (f" {'us':>8s} {'x rnea':>7s}" if "native" in backends else ""))
    for label, f in rows:
        line = (f"{label:52s} {f['rnea_us']:7.2f} {f['evaluate_us']:7.1f} {f['evaluate_ratio']:7.1f} "
                f"{f['step_python_us']:8.1f} {f['step_python_ratio']:7.1f}")
        if "native" in backends:
            if f.get("step_native_us") is None:
                line += f" {'n/a':>8s} {'':>7s}"
            else:
                line += f" {f['step_native_us']:8.2f} {f['step_native_ratio']:7.1f}"
        print(line)
    for label, f in rows:
        print(f"  of which argument checks, {label.split(' (')[0]}: inputs {f['input_checks_us']:.2f} us, "
              f"outputs {f['output_checks_us']:.2f} us")
    if e2e:
        from .loop_bench import e2e_table

        if progress is not None:
            progress.note("timing the sampled loop end to end (Panda, 1 kHz, 10 s, each plant and backend) ...")
        out["end_to_end"] = e2e_table(backends)
    if sim:
        print("paper run (section 6.6, 10 s simulated, rac.experiments.paper.run_adaptive):")
        out["paper_run"] = _paper_runs((None, "rk4"), backends, progress, real_time=True)
    if integrators:
        from ..sim.integrate import METHODS

        print(f"the paper run by integrator (rtol 1e-7, atol 1e-9; rk4 at {1e-3 / RK4_SUBSTEPS * 1e3:g} ms):")
        out["integrators"] = _paper_runs(METHODS, backends, progress, real_time=False)
    if progress is not None:
        progress.close()
    print(f"load average at the end: {'%.2f %.2f %.2f' % os.getloadavg() if hasattr(os, 'getloadavg') else 'n/a'}")
    return out


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="rac bench", description=__doc__)
    ap.add_argument("--repeat", type=int, default=2000,
                    help="calls per timing batch (best of 7 batches, best of 3 rounds)")
    ap.add_argument("--no-sim", action="store_true", help="skip the paper runs")
    ap.add_argument("--integrators", action="store_true", help="also run the paper's run with every method")
    a = ap.parse_args(argv)
    run(a.repeat, sim=not a.no_sim, integrators=a.integrators)
    return 0
