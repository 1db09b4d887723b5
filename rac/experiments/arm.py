"""The adaptive law on a real arm's model, as one experiment: config -> run -> result, metrics.

:class:`ArmConfig` holds every choice of a run (robot, task, path, gains, objective,
plant and its extras, loop rate, limits); :func:`run_arm` runs it and returns an
:class:`ArmRun` (the :class:`~rac.sim.SimulationResult`, the metrics block, and the
divergence if there was one); :meth:`ArmRun.save` writes ``run.npz`` and
``metrics.json``. ``rac simulate`` is a thin layer over this, so a script does what
the CLI does in one call, and a sweep is a loop::

    from dataclasses import replace
    from rac.experiments.arm import ArmConfig, run_arm

    base = ArmConfig("panda", plant="mujoco", rate=1000.0, payload=1.0, duration=10.0)
    for scale in (0.0, 0.5, 1.0):
        print(scale, run_arm(replace(base, theta_scale=scale)).metrics["e_rms_last_5s"])

Defaults for the arms rac knows (:data:`KNOWN_ARMS`: Panda, UR5, Kinova Gen2 6-dof):
the controlled frame, a start q0 away from singularities of the position task and,
for Panda, the fingers locked. Any other URDF needs ``frame`` (and usually ``q0``).

The "true" arm is the plant: the URDF's model plus ``payload`` kg at the frame, and on
the MuJoCo plant armature, damping and Coulomb friction. The controller knows none of
these; its θ̂(0) is ``theta_scale`` times the URDF's base parameters (0: from zero).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import sim as _sim
from ..controllers import AdaptiveController
from ..controllers.saturation import Limited
from ..controllers.weighting import Constant, PaperWeighting, Saturated, safe_w_max
from ..errors import Advice, RacError, SimulationDivergedError
from ..robot import load_robot
from ..robot.registry import arm_defaults
from ..robot.regressor import PinocchioRegressor
from ..sim import PinocchioPlant, SimulationResult
from ..task.tasks import make_task
from ..task.trajectories import Circle, FromCallable
from .metrics import METRICS_FORMAT, RMS_WINDOW, rms_window


class ExperimentConfigError(RacError, ValueError):
    """A field of :class:`ArmConfig` has a value the experiment cannot use."""


#: the arms with defaults (frame, q0, locked joints): :data:`rac.robot.registry.KNOWN_ROBOTS`
KNOWN_ARMS = arm_defaults()

TASKS = ("planar", "position", "pose")
PATHS = ("circle", "line", "minjerk")
OBJECTIVES = ("quadratic", "joint-limits", "manipulability", "paper", "none")
PLANTS = ("pinocchio", "mujoco")
UPDATES = ("explicit", "implicit")


def controller_laws() -> tuple[str, ...]:
    """The update laws this rac's AdaptiveController offers (``law=...``; today the paper's ``"gradient"``).

    Read from the controller itself (a ``LAWS`` attribute of the class or of
    :mod:`rac.controllers.adaptive`), so an experiment file's ``controller.law`` accepts a law as
    soon as the controller has it.
    """
    import inspect

    from ..controllers import adaptive

    laws = getattr(AdaptiveController, "LAWS", None) or getattr(adaptive, "LAWS", None)
    if laws:
        return tuple(laws)
    if "law" in inspect.signature(AdaptiveController).parameters:  # a law= without a published list:
        return _ANNOUNCED_LAWS  # the names announced for it; the controller itself refuses the others at build
    return ("gradient",)


#: the update laws announced for AdaptiveController(law=...) (gradient: eq. (22); the others from
#: their reference papers), accepted when the controller takes law= but publishes no LAWS
_ANNOUNCED_LAWS = ("gradient", "composite", "concurrent", "consistent")


@dataclass(frozen=True)
class ArmConfig:
    """Every setting of an arm experiment (SI units; joint vectors in model order).

    Robot and task:
        robot: an example-robot-data name (``"panda"``, ``"ur5"``, ``"kinova"``...), ``"rpr"``
            or a URDF path.
        frame: controlled frame (default: :data:`KNOWN_ARMS`; required for other robots).
        locked_joints: joints locked at their neutral value (default: the arm's, e.g.
            Panda's fingers; ``()`` for none).
        q0: start configuration (default: the arm's, else the neutral one).
        task: ``"planar"`` (x, y), ``"position"`` (x, y, z) or ``"pose"`` (6-D; needs n > 6); default
            the arm's (``"position"``; the RPR's ``"planar"``).
    Path (starting at the frame's position at q0; a pose path holds its orientation):
        path: ``"circle"`` (radius, period, in the world x-y plane, centre at -radius along x or
            ``center``; defaults 0.1 m, 4 s, and for ``"rpr"`` the paper's circle of section 6.2),
            ``"line"`` (constant speed) or ``"minjerk"`` (rest to rest) to x(q0) +
            ``displacement`` in ``move_time`` s.
        duration: simulated time, s (default 4; ``"rpr"``: the paper's 10).
    Gains (eq. (9), eq. (18), eq. (22)):
        kr: K_r = kr M(q0) (the controller's model), 1/s.   gamma_inv: Γ⁻¹ = gamma_inv I.
        gamma, lam: γ and λ of eq. (9).
        objective: H of the null-space term: ``"quadratic"`` (½ w |q - q0|²),
            ``"joint-limits"``, ``"manipulability"`` or ``"none"``; ``objective_weight`` w.
        weighting: ``"paper"`` (section 6.6) or ``"constant"`` (w = 1).
        w_max: cap on w_t: ``"safe"`` (:func:`rac.safe_w_max` for the sample period, for
            the explicit update of a sampled loop; no cap for the ODE or the implicit
            update), a number, or None (no cap).
        update: how a sampled loop advances θ̂: ``"explicit"`` (θ̂ += T θ̂̇) or
            ``"implicit"`` (the update of :mod:`rac.controllers.adaptation`, stable without a
            cap on w_t, where this rac has it).
        singular: near a singular J, ``"raise"`` (stop the run) or ``"damped"`` (the damped
            pseudo-inverse of :class:`rac.task.redundancy.Damping` with its default schedule, where
            this rac has it).
        theta_scale: θ̂(0) = theta_scale × the URDF's base parameters (0: θ̂(0) = 0).
        adapt: False freezes θ̂ (non-adaptive).
        theta_bar, sigma0: eq. (23)'s σ-modification (default off).
        law: the update law of θ̂ (:func:`controller_laws`: ``"gradient"``, the paper's eq. (22),
            and any law this rac's AdaptiveController adds: :data:`rac.controllers.update_laws.LAWS`).
        law_k_p, law_k_c, law_stack: the composite and concurrent laws' prediction-error weight k_p, stack
            weight k_c and stack size (:mod:`rac.controllers.update_laws`; λ_f = 10 1/s).
        columns: extra regressor columns, a subset of ``("armature", "viscous", "coulomb")``
            (:class:`rac.robot.extra_columns.ExtendedRegressor`; default none: the rigid-body base set).
    Plant (the "true" arm, unknown to the controller):
        plant: ``"pinocchio"`` or ``"mujoco"``.   payload: extra kg at the frame.
        payload_com: where that point mass sits, (x, y, z) in m in the frame's coordinates
            (default its origin).
        armature (kg m²), damping (N m s/rad; on Pinocchio: viscous friction), friction
            (Coulomb, N m; MuJoCo only).
        torque_limits: the plant saturates τ at the URDF effort limits.
        torque_rate_limit: N m/s (sampled loops), e.g. 1000 for libfranka.
        anti_windup: with limits, the controller limits its own command the same way and
            freezes θ̂ while it does (:class:`rac.controllers.saturation.Limited`).
    Loop:
        rate: sample rate (Hz) of a sampled loop (``controller.step``, zero-order hold), or
            None for the continuous closed loop (ODE).
        substeps: plant steps per sample period (None: the plant's default; MuJoCo's is 1 RK4 step,
            see :data:`rac.sim.mujoco_plant.DEFAULT_SUBSTEPS`).   output_period: ODE output period, s.
        method, rtol, atol: the ODE integrator (:data:`rac.sim.METHODS`) and its tolerances.
    Measurement noise (sampled loops only):
        noise_q (rad or m), noise_qd (rad/s or m/s): standard deviations of white Gaussian noise
            added to the q and q̇ the controller reads each period (the plant's state is exact).
        seed: seed of the noise generator (the run is a function of the config and this seed).

    Frozen: derive variants with :func:`dataclasses.replace` (a sweep point is one).
    """

    robot: str = "panda"
    frame: str | None = None
    locked_joints: tuple | None = None
    q0: tuple | None = None
    task: str | None = None
    path: str = "circle"
    radius: float | None = None
    period: float | None = None
    center: tuple | None = None
    displacement: tuple = (0.1, 0.0, 0.0)
    move_time: float = 2.0
    duration: float | None = None
    kr: float = 100.0
    gamma_inv: float = 0.02
    gamma: float = 10.0
    lam: float = -1.0
    objective: str | None = None
    objective_weight: float = 1.0
    weighting: str = "paper"
    w_max: float | str | None = "safe"
    update: str = "explicit"
    singular: str = "raise"
    theta_scale: float = 0.8
    adapt: bool = True
    theta_bar: float = float("inf")
    sigma0: float = 0.0
    plant: str = "pinocchio"
    payload: float = 0.0
    payload_com: tuple = (0.0, 0.0, 0.0)
    armature: float = 0.0
    damping: float = 0.0
    friction: float = 0.0
    torque_limits: bool = False
    torque_rate_limit: float | None = None
    anti_windup: bool = True
    rate: float | None = None
    substeps: int | None = None
    output_period: float = 1e-3
    law: str = "gradient"
    law_k_p: float = 1.0
    law_k_c: float = 1.0
    law_stack: int = 30
    columns: tuple = ()
    method: str = _sim.DEFAULT_METHOD
    rtol: float = 1e-7
    atol: float = 1e-9
    noise_q: float = 0.0
    noise_qd: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name, allowed in (("task", TASKS + (None,)), ("path", PATHS), ("objective", OBJECTIVES + (None,)),
                              ("plant", PLANTS),
                              ("weighting", ("paper", "constant")), ("update", UPDATES),
                              ("singular", ("raise", "damped"))):
            if getattr(self, name) not in allowed:
                raise ExperimentConfigError(f"{name} = {getattr(self, name)!r}; choose one of {', '.join(allowed)}")
        from ..robot.extra_columns import EXTRAS

        bad = [c for c in self.columns if c not in EXTRAS]
        if bad:
            raise ExperimentConfigError(f"columns {bad}; choose among {', '.join(EXTRAS)}")
        if self.rate is not None and not (np.isfinite(self.rate) and self.rate > 0):
            raise ExperimentConfigError(f"rate must be a sample rate > 0 Hz (or None for the ODE), got {self.rate}")
        if self.duration is not None and not (np.isfinite(self.duration) and self.duration > 0):
            raise ExperimentConfigError(f"duration must be > 0 s, got {self.duration}")
        if isinstance(self.w_max, str) and self.w_max != "safe":
            raise ExperimentConfigError(f"w_max must be 'safe', a number or None, got {self.w_max!r}")
        com = self.payload_com
        if (not isinstance(com, (tuple, list)) or len(com) != 3
                or not all(isinstance(v, (int, float, np.floating, np.integer)) and np.isfinite(v) for v in com)):
            raise ExperimentConfigError(f"payload_com must be three finite numbers (x, y, z) in m, got {com!r}")
        object.__setattr__(self, "payload_com", tuple(float(v) for v in com))
        if self.plant == "pinocchio" and self.friction:
            raise ExperimentConfigError("friction (Coulomb, --friction) needs the MuJoCo plant; the Pinocchio plant "
                                        "has viscous damping only").advise(
                Advice("plant", "set plant='mujoco' (or damping=...)", "add --plant mujoco (or use --damping)"))
        if self.torque_rate_limit is not None and self.rate is None:
            raise ExperimentConfigError("torque_rate_limit (--torque-rate-limit) needs a sampled loop").advise(
                Advice("rate", "set rate, e.g. 1000 Hz", "add --rate, e.g. --rate 1000"))
        laws = controller_laws()
        if self.law not in laws:
            raise ExperimentConfigError(f"law = {self.law!r}; this rac's AdaptiveController offers {', '.join(laws)}")
        if self.method not in _sim.METHODS:
            raise ExperimentConfigError(f"method = {self.method!r}; choose one of {', '.join(_sim.METHODS)}")
        for name in ("rtol", "atol"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ExperimentConfigError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("noise_q", "noise_qd"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ExperimentConfigError(f"{name} must be a standard deviation >= 0, got {getattr(self, name)}")
        if (self.noise_q or self.noise_qd) and self.rate is None:
            raise ExperimentConfigError("noise_q/noise_qd (measurement noise) need a sampled loop (set rate)")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ExperimentConfigError(f"seed must be an integer >= 0, got {self.seed!r}")

    def resolved(self) -> "ArmConfig":
        """This config with the known arm's defaults filled in (frame, q0, locked joints)."""
        d = KNOWN_ARMS.get(self.robot)
        frame, q0, locked = self.frame, self.q0, self.locked_joints
        if d is not None:
            frame = frame or d.frame
            locked = d.locked_joints if locked is None else locked
            q0 = d.q0 if q0 is None else q0
        if frame is None:
            _missing_file(self.robot)
            raise ExperimentConfigError(f"robot {self.robot!r} is not one rac knows ({', '.join(KNOWN_ARMS)})").advise(
                Advice("frame", "give the controlled frame (frame=...)", "give the controlled frame (--frame NAME)"))
        own = d is not None and (self.locked_joints is None or tuple(self.locked_joints) == tuple(d.locked_joints))
        if d is not None and self.q0 is None and not own:
            q0 = None  # the default q0 is for the arm's own locked joints: build() asks for one

        # the arm's run (circle, duration, H) goes with its own start: with a q0 of the user's, the generic defaults
        own_run = d is not None and self.q0 is None

        def default(name, fallback, run=True):
            value = getattr(self, name)
            if value is not None:
                return value
            known = getattr(d, name, None) if d is not None and (own_run or not run) else None
            return fallback if known is None else known

        return replace(self, frame=frame, q0=None if q0 is None else tuple(float(v) for v in q0),
                       locked_joints=tuple(locked or ()), task=default("task", "position", run=False),
                       radius=default("radius", 0.1), period=default("period", 4.0),
                       duration=default("duration", 4.0), center=default("center", None),
                       objective=default("objective", "quadratic"))

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else (None if isinstance(v, float) and not np.isfinite(v) else v))
                for k, v in d.items()}


def _missing_file(robot: str) -> None:
    """RobotFileNotFoundError for a robot given as a path (it ends in .urdf or has a /) that does not exist."""
    from ..errors import RobotFileNotFoundError

    if (robot.endswith(".urdf") or "/" in robot) and not Path(robot).exists():
        raise RobotFileNotFoundError(f"URDF file {robot!r} not found")


@dataclass
class ArmRun:
    """The outcome of :func:`run_arm`.

    Attributes:
        config: the resolved config.   result: the run (partial if it diverged).
        metrics: the metrics block (keys of ``rac reproduce``'s experiment blocks, plus
            ``limits`` and, for a diverged run, ``diverged``).
        failure: the SimulationDivergedError, or None.
        extras: facts of the set-up (w_max used, plant check errors...).
    """

    config: ArmConfig
    result: SimulationResult | None
    metrics: dict
    failure: SimulationDivergedError | None = None
    extras: dict = field(default_factory=dict)

    def save(self, out: str | Path) -> Path:
        """Write ``out/run.npz`` and ``out/metrics.json`` (each atomically); returns ``out``.

        ``metrics.json`` has ``complete``: false for a diverged or interrupted run.
        """
        from ..io import atomic_write_text, make_output_dir

        out = make_output_dir(out, "out")
        if self.result is not None:
            self.result.save(out / "run.npz")
        complete = self.failure is None and "interrupted" not in self.metrics
        doc = {"format": METRICS_FORMAT, "complete": complete, "config": self.config.to_dict(),
               "setup": self.extras, "experiments": {"arm": self.metrics}}
        if not complete:
            doc["reason"] = str(self.failure) if self.failure is not None else "interrupted (KeyboardInterrupt)"
        atomic_write_text(out / "metrics.json", json.dumps(doc, indent=2, default=_json_default) + "\n")
        return out


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _need(module, name: str, what: str):
    obj = getattr(module, name, None)
    if obj is None:
        raise ExperimentConfigError(f"{what} needs {module.__name__}.{name}, which this version of rac does not have")
    return obj


def _path(cfg: ArmConfig, task, q0: np.ndarray):
    from ..task import trajectories

    x0 = task.value(q0)
    p0 = np.asarray(x0.translation if cfg.task == "pose" else x0, dtype=float)
    k = p0.shape[0]
    if cfg.path == "circle":
        off = np.zeros(k)
        off[0] = cfg.radius
        plane = None if k == 2 else ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
        center = p0 - off
        if cfg.center is not None:  # a given centre (the paper's circle), in the task's k coordinates
            center = np.zeros(k)
            c = np.asarray(cfg.center, dtype=float)[:k]
            center[:c.size] = c
            if k == 3 and c.size == 2:
                center[2] = p0[2]
        pos = Circle(center=tuple(center), radius=cfg.radius, period=cfg.period, plane=plane)
    else:
        disp = np.zeros(k)
        given = np.asarray(cfg.displacement, dtype=float)
        if given.size > k and np.any(given[k:]):
            raise ExperimentConfigError(f"displacement (--displacement) {tuple(given.tolist())} has {given.size} "
                                        f"values but the {cfg.task} task moves in {k} (x, y{', z' if k == 3 else ''})"
                                        f": give {k}")
        given = given[:k]
        disp[:given.size] = given
        cls = _need(trajectories, "Line" if cfg.path == "line" else "MinimumJerk", f"path {cfg.path!r}")
        pos = cls(tuple(p0), tuple(p0 + disp), cfg.move_time)
    if cfg.task != "pose":
        return pos
    R0 = np.array(x0.rotation)
    pose_path = getattr(trajectories, "PosePath", None)
    if pose_path is not None:
        return pose_path(pos, R0)
    import pinocchio as pin

    def sample(t):  # the position path with the start orientation held
        p, pd, pdd = pos.sample(t)
        z = np.zeros(3)
        return pin.SE3(R0, np.asarray(p)), np.concatenate([pd, z]), np.concatenate([pdd, z])

    return FromCallable(sample)


def _objective(cfg: ArmConfig, task, robot, q0):
    from ..task import objectives

    if cfg.objective == "none":
        return None
    if cfg.objective == "quadratic":
        return objectives.Quadratic(q0, cfg.objective_weight)
    if cfg.objective == "paper":  # H of section 6.1 centred at r1 = 0.6 (section 6.3; ERRATA item 6), RPR only
        if robot.name != "rpr":
            raise ExperimentConfigError(f"objective 'paper' is the RPR arm's H (section 6.1), not {robot.name}'s")
        return objectives.paper_objective(0.6, 100.0 * cfg.objective_weight, cfg.objective_weight)
    if cfg.objective == "joint-limits":
        return _need(objectives, "JointLimits", "objective 'joint-limits'").of(robot, cfg.objective_weight)
    return _need(objectives, "Manipulability", "objective 'manipulability'")(task, cfg.objective_weight)


def _law_options(cfg: ArmConfig) -> dict:
    """Keyword arguments of AdaptiveController for ``update`` and ``singular`` (checked to exist)."""
    import inspect

    accepted = inspect.signature(AdaptiveController).parameters
    opts: dict = {}
    if "law" in accepted:
        opts["law"] = cfg.law
    if cfg.update != "explicit":
        if "update" not in accepted:
            raise ExperimentConfigError(f"update = {cfg.update!r} needs AdaptiveController(update=...), which this "
                                        "version of rac does not have")
        opts["update"] = cfg.update
    if cfg.law != "gradient":
        from ..controllers.update_laws import make_law

        options = {} if cfg.law not in ("composite", "concurrent") else {"k_p": cfg.law_k_p}
        if cfg.law == "concurrent":
            options.update(k_c=cfg.law_k_c, stack_size=cfg.law_stack)
        opts["law"] = make_law(cfg.law, **options)
    if cfg.singular == "damped":
        from ..task import redundancy

        damping = _need(redundancy, "Damping", "singular = 'damped'")
        if "damping" not in accepted:
            raise ExperimentConfigError("singular = 'damped' needs AdaptiveController(damping=...), which this "
                                        "version of rac does not have")
        opts["damping"] = damping()
    return opts


def load_model(robot: str, locked_joints: tuple) -> tuple:
    """(Robot, PinocchioRegressor) of a robot name or URDF path: the part of :func:`build` a sweep
    worker caches. The plant copies the model before it adds a payload, and the runs of one worker
    are sequential (one thread), so one model and its Data serve every run."""
    robot_ = load_robot(robot, locked_joints=locked_joints)
    return robot_, PinocchioRegressor(robot_)


def build(cfg: ArmConfig, names: dict | None = None, models=None) -> tuple:
    """(controller, plant, q0 (n,), extras dict) for a resolved or unresolved config.

    ``names`` maps field names to what error messages call them (the CLI: ``{"q0": "--q0"}``).
    ``models(robot, locked_joints) -> (Robot, regressor)`` replaces :func:`load_model` (a cache).
    """
    cfg = cfg.resolved()
    names = names or {}
    robot, reg = (models or load_model)(cfg.robot, cfg.locked_joints)  # unknown joints to lock fail here
    d = KNOWN_ARMS.get(cfg.robot)
    if d is not None and cfg.q0 is None:
        raise ExperimentConfigError(f"the default q0 of {cfg.robot} is for the model with "
                                    f"{', '.join(d.locked_joints) or 'no joint'} locked (--lock)").advise(
            Advice("q0", "with other locked joints give the start configuration (q0=...)",
                   "with other locked joints give the start configuration (--q0 ...)"))
    q0 = robot.neutral() if cfg.q0 is None else robot.check_q(cfg.q0, names.get("q0", "q0"))
    outside = (np.flatnonzero((q0 < robot.lower_limits) | (q0 > robot.upper_limits))
               if names.get("q0") == "--q0" else ())  # rac simulate's --q0 only
    if len(outside):  # on the command line, a start outside the URDF's range is a typo (a script may study one)
        from ..errors import JointRangeError

        j = int(outside[0])
        raise JointRangeError(f"{names.get('q0', 'q0')}[{j}] = {q0[j]:g} is outside the range "
                              f"[{robot.lower_limits[j]:g}, {robot.upper_limits[j]:g}] of joint "
                              f"{robot.joint_names[j]!r}")
    task = make_task(cfg.task, robot, cfg.frame)  # raises NotRedundantError for m >= n
    traj = _path(cfg, task, q0)
    if cfg.law == "consistent":  # per-link parameters (rac.controllers.update_laws.ConsistentLaw)
        if cfg.columns:
            raise ExperimentConfigError("law 'consistent' estimates the 10 parameters of each link: it takes no "
                                        "extra columns (--columns)")
        reg = PinocchioRegressor(robot, base=False)
    elif cfg.columns:
        from ..robot.extra_columns import ExtendedRegressor

        reg = ExtendedRegressor(robot, extras=tuple(cfg.columns))
    theta_urdf = reg.parameters_of(robot)
    M0 = robot.mass_matrix(q0)
    K_r = cfg.kr * M0
    extras: dict = {"robot": robot.name, "n": robot.nq, "frame": cfg.frame, "n_params": reg.n_params}
    weighting = PaperWeighting() if cfg.weighting == "paper" else Constant()
    law_options = _law_options(cfg)
    w_max = cfg.w_max
    if w_max == "safe":
        w_max = None
        if cfg.rate is not None and cfg.update == "explicit":
            probe = AdaptiveController(task, traj, reg, K_r=K_r, Gamma_inv=cfg.gamma_inv, gamma=cfg.gamma, lam=cfg.lam)
            Y = probe.evaluate(0.0, q0, np.full(robot.nq, 0.5), theta_urdf).Y
            w_max = safe_w_max(1.0 / cfg.rate, Y, probe.Gamma_inv, M0)
    if w_max is not None:
        weighting = Saturated(weighting, w_max=float(w_max))
    extras["w_max"] = None if w_max is None else float(w_max)
    ctrl = AdaptiveController(
        task, traj, reg, K_r=K_r, Gamma_inv=cfg.gamma_inv, gamma=cfg.gamma, lam=cfg.lam,
        objective=_objective(cfg, task, robot, q0), weighting=weighting, theta_bar=cfg.theta_bar,
        sigma0=cfg.sigma0, theta_hat0=cfg.theta_scale * theta_urdf, adapt=cfg.adapt, **law_options,
    )
    limits = dict(torque_limits=cfg.torque_limits, torque_rate_limit=cfg.torque_rate_limit)
    substeps = {} if cfg.substeps is None else {"substeps": cfg.substeps}  # None: the plant's default
    if cfg.plant == "mujoco":
        from ..sim.mujoco_plant import MuJoCoPlant

        plant = MuJoCoPlant(robot, armature=cfg.armature, damping=cfg.damping, friction=cfg.friction,
                            payload_mass=cfg.payload, payload_frame=cfg.frame, payload_com=cfg.payload_com,
                            **substeps, **limits)
        extras["plant"] = plant.describe()
    else:
        plant = PinocchioPlant(robot, payload_mass=cfg.payload, payload_frame=cfg.frame,
                               payload_com=cfg.payload_com, friction=cfg.damping,
                               armature=cfg.armature, **substeps, **limits)
        extras["plant"] = {"kind": "pinocchio", "substeps": plant.substeps}
    if (cfg.torque_limits or cfg.torque_rate_limit is not None) and cfg.anti_windup:
        ctrl = Limited(ctrl, effort="urdf" if cfg.torque_limits else None, rate=cfg.torque_rate_limit)
    if cfg.noise_q or cfg.noise_qd:
        from ..controllers.noise import MeasurementNoise

        ctrl = MeasurementNoise(ctrl, q_std=cfg.noise_q, qd_std=cfg.noise_qd, seed=cfg.seed)
    return ctrl, plant, q0, extras


def theta_metrics(theta_hat_final: np.ndarray, theta_true: np.ndarray | None, consistent: bool | None = None) -> dict:
    """The run block's parameter keys (docs/metrics.md): ``theta_true`` (the plant's θ in the controller's
    parameterisation, or None), ``theta_hat_final``, ``theta_rel_error_final`` ‖θ̂ - θ‖/‖θ‖,
    ``theta_rel_error_max_component_final`` max_i |θ̂_i - θ_i|/|θ_i| over the components with θ_i ≠ 0,
    and ``physically_consistent`` (``consistent``: whether every link stayed realisable at every sample, for
    per-link parameters; None for base parameters, which have no per-link meaning)."""
    th = np.asarray(theta_hat_final, dtype=float)
    block = {"theta_true": None, "theta_hat_final": th.tolist(), "theta_rel_error_final": None,
             "theta_rel_error_max_component_final": None, "physically_consistent": consistent}
    if theta_true is None or np.shape(theta_true) != th.shape:
        return block
    theta = np.asarray(theta_true, dtype=float)
    block["theta_true"] = theta.tolist()
    norm = float(np.linalg.norm(theta))
    if norm > 0:
        block["theta_rel_error_final"] = float(np.linalg.norm(th - theta) / norm)
        nz = np.abs(theta) > 1e-12 * np.abs(theta).max()
        block["theta_rel_error_max_component_final"] = float(np.max(np.abs(th - theta)[nz] / np.abs(theta[nz])))
    return block


def arm_metrics(res: SimulationResult, window: float = RMS_WINDOW, n_params: int | None = None,
                theta_true=None, per_link: bool = False) -> dict:
    """The metrics block of an arm run: the keys of ``rac reproduce``'s ``adaptive`` block
    (without the RPR-specific ``r1_final``, ``q_final_paper``; with ``q_final``) plus
    ``limits`` (:func:`rac.sim.limits.limit_report`, the one limit report) and, for a pose task, the position (m)
    and orientation (rad) parts of the RMS error.

    ``e_rms_last_5s`` is over the last ``window`` s, or the whole run if it is shorter;
    ``e_rms_window_s`` is the span it covers (s).
    Lyapunov entries are None where the plant's θ is not in the controller's
    parameterisation (armature), or V is not recorded (a law with filter states). ``n_params``: the
    size of θ̂ in ``res.theta_hat`` (the law's states follow it); ``theta_true``: the plant's θ for
    :func:`theta_metrics` (default ``res.theta_true``).
    """
    en = np.linalg.norm(res.e, axis=1)
    last, span = rms_window(res.t, window)
    thn = np.linalg.norm(res.theta_hat[:, :n_params], axis=1)
    V = res.V
    known = not np.isnan(V).all()
    dV = np.diff(V)
    block = {
        "e_max": float(en.max()),
        "e_final": float(en[-1]),
        "e_rms_last_5s": float(np.sqrt(np.mean(en[last] ** 2))),
        "e_rms_window_s": span,
        "q_final": res.q[-1].tolist(),
        **theta_metrics(res.theta_hat[-1, :n_params], res.theta_true if theta_true is None else theta_true,
                        _stayed_realisable(res.theta_hat[:, :n_params]) if per_link else None),
        "theta_hat_norm_max": float(thn.max()),
        "tau_max": float(np.nanmax(np.abs(res.tau))),
        "lyapunov_initial": float(V[0]) if known else None,
        "lyapunov_final": float(V[-1]) if known else None,
        "lyapunov_increase_max": (float(max(0.0, np.nanmax(dV))) if dV.size else 0.0) if known else None,
        "joint_limit_violations": int(res.joint_limit_violations),
        "wall_time_s": float(res.info.get("wall_time_s", float("nan"))),
        "integrator_steps": int(res.info.get("steps_accepted", 0)),
    }
    if res.e.shape[1] == 6:
        block["e_position_rms_last_5s"] = float(np.sqrt(np.mean(np.sum(res.e[last, :3] ** 2, axis=1))))
        block["e_rotation_rms_last_5s"] = float(np.sqrt(np.mean(np.sum(res.e[last, 3:] ** 2, axis=1))))
    block["limits"] = res.limits
    return block


def run_arm(cfg: ArmConfig | None = None, out: str | Path | None = None, on_sample=None) -> ArmRun:
    """Build and run an arm experiment; with ``out``, also write ``run.npz`` and ``metrics.json``.

    A run that diverges returns its partial result and metrics (with ``diverged``: time
    and reason) in :attr:`ArmRun.failure` instead of raising, after writing them. An
    interrupted run (Ctrl-C) writes what it computed, where the simulator kept it, and
    re-raises. ``on_sample(t, sample)`` is handed to the simulator (progress, a viewer).

    Raises:
        RacError: (subclasses) for a bad config (unknown robot or frame, a task the arm is
            not redundant for, ...).
    """
    cfg = (cfg or ArmConfig()).resolved()
    ctrl, plant, q0, extras = build(cfg)
    return execute(cfg, ctrl, plant, q0, extras, out=out, on_sample=on_sample)


def _stayed_realisable(theta_hat: np.ndarray) -> bool:
    """Every link realisable (pseudo-inertia ≻ 0) at every sample of θ̂ (N, 10 n) (standard parameters)."""
    from ..controllers.update_laws import realisability_margin

    return bool(all((realisability_margin(th) > 0).all() for th in theta_hat))


def _theta_of(ctrl, plant) -> dict:
    """arm_metrics' ``n_params``, ``theta_true`` and ``per_link`` for this controller and plant."""
    n_params = getattr(ctrl, "n_params", ctrl.p)
    reg = getattr(ctrl, "regressor", None)
    per_link = getattr(reg, "base", True) is False and getattr(reg, "transform", None) is None
    try:
        theta = plant.true_parameters(ctrl.regressor)
    except (AttributeError, TypeError, ValueError):
        theta = None
    return {"n_params": n_params, "theta_true": theta, "per_link": per_link}


def execute(cfg: ArmConfig, ctrl, plant, q0: np.ndarray, extras: dict, out: str | Path | None = None,
            on_sample=None) -> ArmRun:
    """Run what :func:`build` made (the second half of :func:`run_arm`, for callers that need the
    controller or robot before the run, such as a live viewer)."""
    cfg = cfg.resolved()
    t0 = time.perf_counter()
    failure, res = None, None
    try:
        if cfg.rate is None:
            res = _sim.simulate(ctrl, plant, q0, duration=cfg.duration, output_period=cfg.output_period,
                                method=cfg.method, rtol=cfg.rtol, atol=cfg.atol, on_sample=on_sample)
        else:
            res = _sim.simulate_sampled(ctrl, plant, q0, duration=cfg.duration, dt=1.0 / cfg.rate,
                                        on_sample=on_sample)
    except SimulationDivergedError as exc:
        failure, res = exc, exc.partial
    except KeyboardInterrupt as exc:
        partial = getattr(exc, "partial", None)
        if out is not None and partial is not None and len(partial) > 1:
            block = arm_metrics(partial, **_theta_of(ctrl, plant))
            block["interrupted"] = {"t": float(partial.t[-1])}
            ArmRun(cfg, partial, block, None, extras).save(out)
        raise
    block = arm_metrics(res, **_theta_of(ctrl, plant)) if res is not None and len(res) > 1 else {}
    if block:
        from ..sim.limits import excursions_view

        block["limit_excursions"] = excursions_view(block["limits"])  # as in rac reproduce's block (deprecated)
    if failure is not None:
        block["diverged"] = {"t": failure.t, "reason": failure.reason}
    if isinstance(ctrl, Limited):
        extras["adaptation_frozen_samples"] = ctrl.frozen_samples
    extras["total_wall_time_s"] = time.perf_counter() - t0
    run = ArmRun(cfg, res, block, failure, extras)
    if out is not None:
        run.save(out)
    return run
