"""The sampled loop's own cost: a null controller and a null plant (benchmark fixtures) and the
driver overhead they measure.

:class:`NullController` returns a fixed output (τ, θ̂̇, x, x_d, e and the adaptive law's
signals, so the recorder does what it does for the real law) and :class:`NullPlant` returns
the state it is given: a :func:`rac.simulate_sampled` run between the two costs the driver
alone, plus the two calls. :func:`driver_overhead_us` subtracts the calls (timed on their
own) and gives the driver's cost per control sample, µs. Timing only; asserts nothing.
"""

from __future__ import annotations

import time

import numpy as np

from ..controllers.base import Controller, ControllerOutput
from ..sim.plant import Plant
from .bench import _time_us


class NullController(Controller):
    """A controller that computes nothing: ``step`` returns a fixed τ (n,) and keeps a fixed output.

    Args:
        robot: the model (its n, its ``check_q`` for the driver's initial state).
        p: number of parameters (θ̂ stays θ̂(0) = zeros(p)).
        m: task dimension of the outputs' x, x_d, e.
    """

    def __init__(self, robot, p: int = 43, m: int = 3):
        super().__init__(robot, p)
        n = self.n
        self._tau = np.zeros(n)
        self._out = ControllerOutput(tau=self._tau, theta_hat_dot=np.zeros(p), x=np.zeros(m), x_d=np.zeros(m),
                                     e=np.zeros(m), signals={"v": np.zeros(n), "a": np.zeros(n), "rho": np.zeros(n),
                                                             "w": 1.0, "sigma": 0.0, "damping": 0.0})

    def evaluate(self, t, q, qd, theta_hat) -> ControllerOutput:
        return self._out

    def step(self, t, q, qd, dt) -> np.ndarray:
        self.last_output = self._out
        return self._tau


class NullPlant(Plant):
    """A plant that does not move: ``advance`` returns the state it was given, applying τ as given."""

    def __init__(self, n: int):
        self.n = n

    def acceleration(self, t, q, qd, tau) -> np.ndarray:
        return np.zeros(self.n)

    def mass_matrix(self, q) -> np.ndarray:
        return np.eye(self.n)

    def advance(self, t, q, qd, tau, dt):
        self.last_applied_torque = tau
        return q, qd


def _best_per_call(f, calls: int, batches: int = 5) -> float:
    """Best of ``batches`` batches of ``calls`` calls of f(), s per call (:func:`rac.experiments.bench._time_us`)."""
    return _time_us(f, calls, batches) * 1e-6


def driver_overhead_us(robot=None, duration: float = 2.0, dt: float = 1e-3, rounds: int = 5) -> dict:
    """The sampled driver's own cost per control sample, µs (best of ``rounds`` runs).

    Returns ``{"per_sample_us", "loop_us", "calls_us", "samples"}``: the run's wall time per sample
    (``loop_us``), the null controller's ``step`` plus the null plant's ``advance`` and the read of
    ``last_output`` timed alone (``calls_us``), and their difference (``per_sample_us``).
    """
    from ..robot import load_robot
    from ..robot.registry import KNOWN_ROBOTS
    from ..sim.drivers import simulate_sampled

    panda = KNOWN_ROBOTS["panda"]
    if robot is None:
        robot = load_robot("panda", locked_joints=list(panda.locked_joints))
    ctrl, plant = NullController(robot), NullPlant(robot.nq)
    q0 = np.array(panda.q0) if robot.nq == len(panda.q0) else np.zeros(robot.nq)
    qd0 = np.zeros(robot.nq)
    steps = int(round(duration / dt))
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        simulate_sampled(ctrl, plant, q0, duration=duration, dt=dt)
        best = min(best, (time.perf_counter() - t0) / steps)

    def calls():
        tau = ctrl.step(0.1, q0, qd0, dt)
        ctrl.last_output  # noqa: B018 - the driver reads it
        plant.advance(0.1, q0, qd0, tau, dt)
        plant.last_applied_torque  # noqa: B018

    c = _best_per_call(calls, steps)
    return {"per_sample_us": (best - c) * 1e6, "loop_us": best * 1e6, "calls_us": c * 1e6, "samples": steps}


#: the end-to-end run: ``rac simulate panda --rate 1000 --duration 10`` (its defaults otherwise)
E2E_RATE, E2E_DURATION = 1000.0, 10.0


def end_to_end(plant: str, backend: str, duration: float = E2E_DURATION, rate: float = E2E_RATE,
               **options) -> dict:
    """One Panda run of ``rac simulate panda --rate 1000 --duration 10`` on ``plant`` with ``backend``.

    Returns ``{"plant", "backend", "wall_s", "real_time_factor", "e_rms", "samples", "backend_used"}``;
    the wall time is the simulator's (``info["wall_time_s"]``: the run, without building the arm).
    ``options``: further :class:`rac.experiments.arm.ArmConfig` fields (say ``substeps``).
    """
    from ..sim import drivers
    from .arm import ArmConfig, arm_metrics, build

    cfg = ArmConfig(robot="panda", rate=rate, duration=duration, plant=plant, **options).resolved()
    ctrl, plant_obj, q0, _ = build(cfg)
    ctrl.set_backend(backend)
    res = drivers.simulate_sampled(ctrl, plant_obj, q0, duration=cfg.duration, dt=1.0 / cfg.rate)
    wall = float(res.info["wall_time_s"])
    m = arm_metrics(res)
    return {"plant": plant, "backend": backend, "backend_used": ctrl.backend, "wall_s": wall,
            "real_time_factor": duration / wall, "e_rms": m["e_rms_last_5s"], "samples": len(res)}


def import_times(repeat: int = 5) -> dict:
    """Start-up figures, best of ``repeat`` fresh interpreters: ``import rac`` and the usual names
    (``python -X importtime``, ms of the import alone), ``rac --help`` and a bare ``python -c pass``
    (wall, ms, interpreter start included)."""
    import subprocess
    import sys

    def importtime(code: str) -> float:
        """ms of the imports ``code`` makes beyond the interpreter's own (top-level entries of -X importtime)."""
        def total(c: str) -> float:
            err = subprocess.run([sys.executable, "-X", "importtime", "-c", c], capture_output=True, text=True,
                                 timeout=300).stderr
            return sum(int(ln.split("|")[1]) for ln in err.splitlines() if ln.startswith("import time:")
                       and ln.split("|")[-1].startswith(" ") and not ln.split("|")[-1].startswith("  ")
                       and ln.split("|")[1].strip().isdigit()) / 1e3
        return min(total(code) for _ in range(repeat)) - min(total("pass") for _ in range(repeat))

    def wall(args) -> float:
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, *args], capture_output=True, timeout=300)
            best = min(best, (time.perf_counter() - t0) * 1e3)
        return best

    common = "from rac import AdaptiveController, PinocchioPlant, simulate_sampled, load_robot"
    return {"import_rac_ms": importtime("import rac"), "import_common_ms": importtime(common),
            "rac_help_ms": wall(["-m", "rac.cli", "--help"]), "python_ms": wall(["-c", "pass"])}


def e2e_table(backends, plants=("pinocchio", "mujoco"), duration: float = E2E_DURATION) -> dict:
    """The end-to-end figures of ``rac bench``: the RTF of each (plant, backend) run, the driver's
    overhead per sample, the start-up times. Prints them as a table; returns them."""
    import os

    yardstick = rnea_us()
    rows = [end_to_end(p, b, duration=duration) for p in plants for b in backends]
    over = driver_overhead_us()
    imp = import_times()
    print(f"sampled loop end to end: Panda, `rac simulate panda --rate 1000 --duration {duration:g}` "
          f"(load average {'%.2f' % os.getloadavg()[0]}):")
    print(f"  {'plant':10s} {'backend':8s} {'wall (s)':>9s} {'real-time factor':>17s} {'e_rms (m)':>11s}")
    for r in rows:
        print(f"  {r['plant']:10s} {r['backend_used']:8s} {r['wall_s']:9.2f} {r['real_time_factor']:17.1f} "
              f"{r['e_rms']:11.3e}")
    print(f"  driver overhead (null controller, null plant): {over['per_sample_us']:.1f} us per sample")
    print(f"  start-up: import rac {imp['import_rac_ms']:.0f} ms; `from rac import AdaptiveController, ...` "
          f"{imp['import_common_ms']:.0f} ms; `rac --help` {imp['rac_help_ms']:.0f} ms wall "
          f"(python -c pass: {imp['python_ms']:.0f} ms)")
    print(f"  yardstick: one Panda rnea {yardstick:.2f} us now ({IDLE_RNEA_US} us on the idle machine)")
    return {"runs": rows, "driver_overhead": over, "startup": imp, "rnea_us": yardstick}


#: one Panda ``rnea`` on the idle CI machine (docs/performance.md's controller table), µs
IDLE_RNEA_US = 1.11


def rnea_us() -> float:
    """µs of one Panda ``pin.rnea`` now (best of 5 batches): how loaded the machine is, against
    :data:`IDLE_RNEA_US`."""
    import pinocchio as pin

    from ..robot import load_robot

    robot = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    q, z = np.full(robot.nq, 0.1), np.zeros(robot.nq)
    return _best_per_call(lambda: pin.rnea(robot.model, robot.data, q, q, z), 5000) * 1e6
