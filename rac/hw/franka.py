"""Any rac Controller on a Franka arm (FR3 or Panda) through pylibfranka's readOnce/writeOnce, at 1 kHz.

:class:`FrankaArm` connects (``pylibfranka.Robot(host, RealtimeConfig.kIgnore)`` unless told to
enforce real time), reads the state into rac's conventions (q, q̇ in the URDF's joint order,
the measured torque τ_J) and checks at connect time that rac's :class:`~rac.robot.Robot`
is the arm it talks to (:meth:`FrankaArm.check_model`): its seven movable joints end in
``joint1`` ... ``joint7`` in that order, and at three configurations its Jacobian of the flange
(``<prefix>link8`` composed with the robot's ``F_T_EE``) and its gravity torques agree with
libfranka's own model. A mismatch is refused (:class:`~rac.errors.RobotModelMismatchError`).

:meth:`FrankaArm.run` drives a controller, one cycle per robot state:

* **gravity as the robot does it**: the robot adds its own g(q), so the command is
  τ_c = τ − ĝ(q). ĝ is rac's model's g(q) (``gravity="urdf"``, the default: checked against
  libfranka's model at connect time, so it is the robot's to the check's tolerance) or
  libfranka's ``Model.gravity(state)`` every cycle (``gravity="libfranka"``: the robot's
  model with the load it was told of; it uses the state's base acceleration ``O_ddP_O``);
* start ramp, optional low-pass and the torque-rate limit (:mod:`rac.hw.command`);
* the **watchdog**: an iteration or a robot period longer than ``overrun`` s, a non-finite
  state or command, a joint outside its URDF position range (or above its velocity limit), a
  commanded torque τ_c + ĝ above the URDF effort limit, or a controller exception sends zero
  torque with ``motion_finished``, stops the robot and raises the named
  :class:`~rac.errors.WatchdogError` subclass, with the run recorded up to there in
  ``partial``; the robot's own reflexes (libfranka's ControlException:
  ``communication_constraints_violation``, ``tau_j_range_violation``...) end the same way as a
  :class:`~rac.errors.RobotReflexError` naming them; Ctrl-C stops the same way and re-raises
  KeyboardInterrupt (``.partial`` set);
* everything is recorded into a :class:`~rac.sim.SimulationResult` that ``rac view`` replays:
  what the controller returned (τ, θ̂, x, x_d, e, its signals) and, as signals,
  ``tau_command`` (what was written), ``gravity`` (ĝ), ``tau_J`` (measured), ``period``
  (the robot's time since the previous state, s), ``iteration`` (the client's read-to-write
  time, s) and ``success_rate`` (the robot's ``control_command_success_rate``).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..controllers.base import Controller
from ..errors import (
    ArgumentError,
    CommandLimitError,
    ControllerFailedError,
    LoopOverrunError,
    NonFiniteCommandError,
    RobotConnectionError,
    RobotModelMismatchError,
    RobotReflexError,
    RobotUnavailableError,
)
from ..robot import Robot
from ..sim.result import SimulationResult
from .command import FRANKA_PERIOD, FRANKA_TORQUE_RATE, CommandShaper

ARM_JOINT = re.compile(r"^(.*)joint([1-7])$")
#: earth's gravity as libfranka's model takes it (the base acceleration O_ddP_O), m/s²
EARTH_GRAVITY = (0.0, 0.0, -9.81)
GRAVITY_SOURCES = ("urdf", "libfranka")


def _pylibfranka():
    try:
        import pylibfranka
    except ImportError as exc:
        raise RobotUnavailableError(f"rac.hw.franka needs pylibfranka (pip install 'rac[franka]'): {exc}") from None
    return pylibfranka


def arm_joints(robot: Robot) -> tuple[str, list[str]]:
    """(prefix, the seven joint names) of a Franka model; RobotModelMismatchError unless they are
    exactly ``<prefix>joint1`` ... ``<prefix>joint7`` in model order (lock the fingers)."""
    names = list(robot.joint_names)
    found = [ARM_JOINT.match(n) for n in names]
    if len(names) != 7 or any(m is None for m in found) or [int(m.group(2)) for m in found] != list(range(1, 8)) \
            or len({m.group(1) for m in found}) != 1:
        raise RobotModelMismatchError(f"{robot.name}: a Franka arm has the joints <prefix>joint1..7 in this order, "
                                      f"rac's model has {names} (lock the fingers, e.g. locked_joints=[...finger...])")
    return found[0].group(1), names


@dataclass
class LoopStats:
    """Loop figures of a run (s): the robot's period between states, the client's iteration, success rate."""

    period_mean_s: float
    period_p99_s: float
    period_max_s: float
    iteration_mean_s: float
    iteration_p99_s: float
    iteration_max_s: float
    command_success_rate: float
    cycles: int

    @classmethod
    def of(cls, period: np.ndarray, iteration: np.ndarray, success: np.ndarray) -> "LoopStats":
        p = period[1:] if len(period) > 1 else period  # the first state has no predecessor
        f = lambda a, g: float(g(a)) if a.size else float("nan")  # noqa: E731
        return cls(f(p, np.mean), f(p, lambda a: np.percentile(a, 99)), f(p, np.max),
                   f(iteration, np.mean), f(iteration, lambda a: np.percentile(a, 99)), f(iteration, np.max),
                   f(success, lambda a: a[-1]), int(len(period)))

    def to_dict(self) -> dict:
        return {"loop_period_mean_s": self.period_mean_s, "loop_period_p99_s": self.period_p99_s,
                "loop_period_max_s": self.period_max_s, "loop_iteration_mean_s": self.iteration_mean_s,
                "loop_iteration_p99_s": self.iteration_p99_s, "loop_iteration_max_s": self.iteration_max_s,
                "command_success_rate": self.command_success_rate, "cycles": self.cycles}


class FrankaArm:
    """A connection to a Franka arm (or franka-sim), with rac's model of it.

    Args:
        host: the robot's address (pylibfranka dials its port 1337).
        robot: rac's model: seven joints ``<prefix>joint1..7`` (Panda: lock the fingers).
        flange: the flange frame of ``robot`` (default ``<prefix>link8``).
        realtime: enforce a real-time kernel (libfranka's ``kEnforce``); False: ``kIgnore``.
        check: run :meth:`check_model` on connect.
        gravity_tolerance, jacobian_tolerance: its tolerances (N m; m or rad per rad). None for the
            gravity: compare but do not refuse (for ``gravity="libfranka"`` runs, which use the robot's own).

    Raises:
        RobotUnavailableError: no pylibfranka.   RobotConnectionError: nothing answers at ``host``.
        RobotModelMismatchError: ``robot`` is not this arm (see :meth:`check_model`).
    """

    def __init__(self, host: str, robot: Robot, flange: str | None = None, realtime: bool = False,
                 check: bool = True, gravity_tolerance: float | None = 0.5, jacobian_tolerance: float = 1e-3):
        pf = _pylibfranka()
        self._pf = pf
        self.prefix, self.joint_names = arm_joints(robot)
        self.robot = robot
        self.flange = flange or f"{self.prefix}link8"
        robot.frame_id(self.flange)  # UnknownFrameError names it
        self.host = host
        cfg = pf.RealtimeConfig.kEnforce if realtime else pf.RealtimeConfig.kIgnore
        try:
            self.device = pf.Robot(host, cfg)
            self.model = self.device.load_model()
        except (pf.NetworkException, pf.FrankaException, RuntimeError) as exc:
            raise RobotConnectionError(f"cannot connect to a Franka at {host!r} ({type(exc).__name__}: {exc}); "
                                       "pylibfranka dials port 1337 of that host") from None
        self.checks: dict = {}
        if check:
            try:
                self.checks = self.check_model(gravity_tolerance, jacobian_tolerance)
            except BaseException:
                self.close()  # a refused model leaves no connection open
                raise

    def close(self) -> None:
        """Close the connection (the robot serves one client at a time: a second ``FrankaArm`` to the same
        robot blocks, uninterruptibly, inside pylibfranka until the first one is closed)."""
        self.model = None
        self.device = None
        import gc

        gc.collect()  # the pybind11 objects close the TCP connection when they are freed

    def __enter__(self) -> "FrankaArm":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- state ----------------------------------------------------------------------------------------------
    def read(self):
        """The robot's state now (outside a control loop): a pylibfranka RobotState."""
        return self.device.read_once()

    @staticmethod
    def joint_state(state) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q (7,) rad, q̇ (7,) rad/s, τ_J (7,) N m, the measured joint torque) of a RobotState, model order."""
        return np.array(state.q), np.array(state.dq), np.array(state.tau_J)

    # -- the model check --------------------------------------------------------------------------------------
    def _rac_jacobian(self, q: np.ndarray, F_T_EE: np.ndarray) -> np.ndarray:
        import pinocchio as pin

        m, d = self.robot.model, self.robot.data
        fid = self.robot.frame_id(self.flange)
        pin.computeJointJacobians(m, d, q)
        pin.framesForwardKinematics(m, d, q)
        oMf = d.oMf[fid]
        J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED).copy()  # at the flange origin
        r = oMf.rotation @ F_T_EE[:3, 3]  # flange -> end effector, world axes
        J[:3] += -pin.skew(r) @ J[3:]  # v_EE = v_F + ω × r
        return J

    def check_model(self, gravity_tolerance: float | None = 0.5, jacobian_tolerance: float = 1e-3) -> dict:
        """Compare rac's model with libfranka's at the current q and two more configurations.

        Joint order and the flange frame: libfranka's ``zero_jacobian`` (6, 7) of its end effector
        (flange ∘ ``F_T_EE``) against rac's at the same point, to ``jacobian_tolerance`` (m/rad,
        largest entry). Gravity: libfranka's ``Model.gravity`` with the base acceleration set to
        earth's (:data:`EARTH_GRAVITY`) against rac's g(q), to ``gravity_tolerance`` N m (with the
        robot's configured load included on its side). Returns the largest differences.

        Raises:
            RobotModelMismatchError: a difference beyond its tolerance (both are named).
        """
        s = self.read()
        q0 = np.array(s.q)
        F_T_EE = np.array(s.F_T_EE).reshape(4, 4).T  # column-major on the wire
        lo, hi = self.robot.lower_limits, self.robot.upper_limits
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        qs = [q0, mid + 0.3 * half * np.sin(np.arange(1, 8)), mid - 0.4 * half * np.cos(np.arange(1, 8))]
        dJ = dg = 0.0
        for q in qs:
            s.q = q.tolist()
            s.O_ddP_O = list(EARTH_GRAVITY)
            J_f = np.array(self.model.zero_jacobian(s)).reshape(7, 6).T
            dJ = max(dJ, float(np.abs(J_f - self._rac_jacobian(q, F_T_EE)).max()))
            dg = max(dg, float(np.abs(np.array(self.model.gravity(s)) - self.robot.gravity(q)).max()))
        if dJ > jacobian_tolerance:
            raise RobotModelMismatchError(
                f"rac's {self.robot.name} is not the arm at {self.host}: its Jacobian of {self.flange} (with the "
                f"robot's F_T_EE) differs from libfranka's model by {dJ:.3g} (> {jacobian_tolerance:g}): another "
                "joint order, another arm (Panda / FR3) or another flange frame")
        if gravity_tolerance is not None and dg > gravity_tolerance:
            raise RobotModelMismatchError(
                f"rac's {self.robot.name} has other masses than the arm at {self.host}: its gravity torques differ "
                f"from libfranka's model by {dg:.3g} N m (> {gravity_tolerance:g}); use gravity='libfranka' or the "
                "robot's own URDF")
        return {"jacobian_max_difference": dJ, "gravity_max_difference_nm": dg, "configurations": len(qs)}

    # -- the loop ---------------------------------------------------------------------------------------------
    def run(self, controller: Controller, duration: float, *, gravity: str = "urdf", ramp_time: float = 0.5,
            torque_rate_limit: float | None = FRANKA_TORQUE_RATE, lowpass_cutoff: float | None = None,
            overrun: float = 0.005, position_margin: float = 0.0,
            on_sample: Callable | None = None, command_hook: Callable | None = None) -> SimulationResult:
        """Run ``controller`` on the arm for ``duration`` s of robot time (see the module docstring).

        Args:
            controller: any rac Controller for ``self.robot`` (n = 7); its path starts where the arm is.
            duration: s of robot time.
            gravity: ``"urdf"`` (rac's g(q), checked at connect) or ``"libfranka"`` (the robot's model).
            ramp_time: start ramp T_ramp, s.   torque_rate_limit: N m/s (None: off; libfranka: 1000).
            lowpass_cutoff: Hz, or None (no filter).
            overrun: the watchdog's threshold, s, on the client's iteration and the robot's period
                (the FCI's cycle is 1 ms; on a loaded machine raise it, see docs/franka.md).
            position_margin: rad kept inside the URDF position range.
            on_sample: ``on_sample(t, q, qd, output)`` after each write (a live viewer, progress);
                its time counts in the iteration.
            command_hook: ``command_hook(t, tau_c) -> tau_c`` on the command after gravity removal and
                before the ramp and the limiter (tests inject steps with it).

        Returns:
            The recorded run (``info["complete"]`` True).

        Raises:
            WatchdogError: (a subclass) rac's watchdog stopped the robot; ``partial`` is the run so far.
            RobotReflexError: the robot aborted the motion; ``partial`` is the run so far.
            KeyboardInterrupt: Ctrl-C, after stopping the robot; ``partial`` is the run so far.
        """
        if gravity not in GRAVITY_SOURCES:
            raise ArgumentError(f"gravity must be one of {', '.join(GRAVITY_SOURCES)}, got {gravity!r}")
        if controller.n != 7:
            raise ArgumentError(f"the controller drives {controller.n} joints; a Franka arm has 7")
        if not (math.isfinite(duration) and duration > 0):
            raise ArgumentError(f"duration must be > 0 s, got {duration}")
        if not (overrun > 0):
            raise ArgumentError(f"overrun must be > 0 s, got {overrun}")
        pf = self._pf
        shaper = CommandShaper(7, ramp_time=ramp_time, rate=torque_rate_limit, cutoff=lowpass_cutoff)
        rec = _Record(controller, int(duration / FRANKA_PERIOD * 1.05) + 64)
        lo = self.robot.lower_limits + position_margin
        hi = self.robot.upper_limits - position_margin
        vmax, emax = self.robot.velocity_limits, self.robot.effort_limits
        settings = {"host": self.host, "gravity": gravity, "overrun_s": overrun, "position_margin_rad": position_margin,
                    "command": shaper.to_dict(), "model_check": self.checks, "duration": duration,
                    "robot": self.robot.name if self.robot.urdf_path is None
                    else str(Path(self.robot.urdf_path).resolve()),
                    "flange": self.flange}
        zero = pf.Torques([0.0] * 7)
        t = 0.0
        active = None
        try:
            try:
                active = self.device.start_torque_control()
            except (pf.ControlException, pf.CommandException, pf.NetworkException, RuntimeError) as exc:
                raise RobotConnectionError(f"the robot refused torque control ({exc})") from None
            first = True
            while True:
                state, dur = active.readOnce()
                t_read = time.perf_counter()
                period = dur.to_sec()
                if not first:
                    t += period
                q, qd, tau_J = np.array(state.q), np.array(state.dq), np.array(state.tau_J)
                if t > duration:
                    break
                if not (np.isfinite(q).all() and np.isfinite(qd).all()):
                    raise NonFiniteCommandError(f"the robot reported a non-finite state q = {q}, dq = {qd}", t)
                bad = np.flatnonzero((q < lo) | (q > hi))
                if bad.size:
                    raise CommandLimitError(f"{self._name(bad)} outside its URDF range (+{position_margin:g} rad): "
                                            f"q = {q[bad]}", t)
                bad = np.flatnonzero(np.abs(qd) > vmax)
                if bad.size:
                    raise CommandLimitError(f"{self._name(bad)} above its URDF velocity limit: dq = {qd[bad]}", t)
                if not first and period > overrun:
                    raise LoopOverrunError(f"the robot's period was {period * 1e3:.3g} ms (> {overrun * 1e3:g} ms)", t)
                theta = np.array(controller.theta_hat)  # the estimate this sample's τ uses
                try:
                    tau = controller.step(t, q, qd, FRANKA_PERIOD if first else period)
                except Exception as exc:
                    raise ControllerFailedError(f"{type(controller).__name__}.step raised {type(exc).__name__}: "
                                                f"{exc}", t) from exc
                if gravity == "urdf":
                    g = self.robot.gravity(q)
                else:
                    g = np.array(self.model.gravity(state))
                tau_c = tau - g  # the robot adds its own g(q)
                if command_hook is not None:
                    tau_c = np.asarray(command_hook(t, tau_c), dtype=float)
                cmd = shaper.shape(t, tau_c)
                if not np.isfinite(cmd).all():
                    raise NonFiniteCommandError(f"non-finite torque command {cmd}", t)
                bad = np.flatnonzero(np.abs(cmd + g) > emax)
                if bad.size:
                    raise CommandLimitError(f"{self._name(bad)}: commanded torque {(cmd + g)[bad]} N m above the "
                                            f"URDF effort limit {emax[bad]}", t)
                iteration = time.perf_counter() - t_read
                if iteration > overrun:
                    raise LoopOverrunError(f"one iteration took {iteration * 1e3:.3g} ms (> {overrun * 1e3:g} ms)", t)
                active.writeOnce(pf.Torques(cmd.tolist()))
                rec.add(t, q, qd, theta, controller, cmd, g, tau_J, period if not first else float("nan"), iteration,
                        state.control_command_success_rate)
                if on_sample is not None:
                    on_sample(t, q, qd, controller.last_output)
                first = False
            self._finish(active, zero)
        except pf.ControlException as exc:
            names = self._reflexes(exc)
            err = RobotReflexError(f"{', '.join(names) or 'a control exception'} ({exc})", t, errors=names)
            self._stop(None, zero)
            err.partial = rec.result(self.robot, settings, False, str(err))
            raise err from None
        except KeyboardInterrupt as exc:
            self._stop(active, zero)
            exc.partial = rec.result(self.robot, settings, False, "interrupted (KeyboardInterrupt)")
            raise
        except (LoopOverrunError, CommandLimitError, NonFiniteCommandError, ControllerFailedError) as exc:
            self._stop(active, zero)
            exc.partial = rec.result(self.robot, settings, False, str(exc))
            raise
        finally:
            del active  # the motion's handle holds the connection's resources
        return rec.result(self.robot, settings, True, None)

    def _name(self, idx) -> str:
        return ", ".join(self.joint_names[i] for i in idx)

    def _reflexes(self, exc) -> list[str]:
        """The robot's error flags set after a ControlException (its last motion errors), by name."""
        names = []
        try:
            errs = self.device.read_once().last_motion_errors
            names = [n for n in dir(errs) if not n.startswith("_") and getattr(errs, n) is True]
        except Exception:  # the connection may be gone; the message still says what libfranka said
            pass
        if not names:
            names = sorted(set(re.findall(r"[a-z]+(?:_[a-z]+)+_(?:violation|discontinuity|reflex)", str(exc))))
        return names

    def _finish(self, active, zero) -> None:
        """End the motion normally: zero torque with motion_finished."""
        zero.motion_finished = True
        active.writeOnce(zero)

    def _stop(self, active, zero) -> None:
        """Zero torque, motion finished, robot stopped; never raises (the robot may already have stopped)."""
        if active is not None:
            try:
                self._finish(active, zero)
            except Exception:
                pass
        try:
            self.device.stop()
        except Exception:
            pass


class _Record:
    """Preallocated arrays of one run (see the module docstring for what is recorded)."""

    def __init__(self, controller: Controller, N: int):
        self.ctrl, self.N, self.k = controller, N, 0
        self.t = np.zeros(N)
        self.q, self.qd, self.tau = np.zeros((N, 7)), np.zeros((N, 7)), np.zeros((N, 7))
        self.theta = np.zeros((N, controller.p))
        self.cmd, self.g, self.tau_J = np.zeros((N, 7)), np.zeros((N, 7)), np.zeros((N, 7))
        self.period, self.iteration, self.success = np.zeros(N), np.zeros(N), np.zeros(N)
        self.x = self.x_d = self.e = None
        self.signals: dict = {}

    def add(self, t, q, qd, theta, ctrl, cmd, g, tau_J, period, iteration, success) -> None:
        k = self.k
        if k >= self.N:
            return
        out = ctrl.last_output
        if k == 0:
            full = lambda a: np.full((self.N,) + np.shape(a), np.nan)  # noqa: E731
            if out.x is not None:
                self.x, self.x_d, self.e = full(out.x), full(out.x_d), full(out.e)
            self.signals = {n: full(v) for n, v in out.signals.items()}
        self.t[k], self.q[k], self.qd[k], self.tau[k] = t, q, qd, out.tau
        self.theta[k] = theta
        if self.x is not None:
            self.x[k], self.x_d[k], self.e[k] = out.x, out.x_d, out.e
        for n, v in out.signals.items():
            if n in self.signals:
                self.signals[n][k] = v
        self.cmd[k], self.g[k], self.tau_J[k] = cmd, g, tau_J
        self.period[k], self.iteration[k], self.success[k] = period, iteration, success
        self.k = k + 1

    def stats(self) -> LoopStats:
        k = self.k
        return LoopStats.of(self.period[:k], self.iteration[:k], self.success[:k])

    def result(self, robot: Robot, settings: dict, complete: bool, reason: str | None) -> SimulationResult:
        k = self.k
        cut = lambda a: a[:k].copy()  # noqa: E731
        none = np.empty((k, 0))
        signals = {n: cut(v) for n, v in self.signals.items()}
        signals.update(tau_command=cut(self.cmd), gravity=cut(self.g), tau_J=cut(self.tau_J), period=cut(self.period),
                       iteration=cut(self.iteration), success_rate=cut(self.success))
        q = cut(self.q)
        outside = (q < robot.lower_limits) | (q > robot.upper_limits)
        info = dict(settings)
        info.update(complete=complete, loop=self.stats().to_dict(), plant="franka", samples=k)
        if reason is not None:
            info["reason"] = reason
        return SimulationResult(
            t=cut(self.t), q=q, qd=cut(self.qd), tau=cut(self.tau), theta_hat=cut(self.theta),
            x=none if self.x is None else cut(self.x), x_d=none if self.x_d is None else cut(self.x_d),
            e=none if self.e is None else cut(self.e), signals=signals,
            joint_limit_violations=int(outside[0].sum() + np.sum(outside[1:] & ~outside[:-1])) if k else 0,
            joint_limit_samples=int(outside.any(axis=1).sum()), joint_names=list(robot.joint_names), info=info)
