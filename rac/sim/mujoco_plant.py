"""The MuJoCo plant: an independent simulator of the arm, compiled from the same URDF.

:class:`MuJoCoPlant` lets MuJoCo's own dynamics (its composite-rigid-body M, RNE bias
forces, constraint solver and integrators) play the arm, so that a controller built on
the Pinocchio model is tested against code that shares none of it. It adds what a
rigid-body URDF does not say: rotor armature, joint viscous damping, Coulomb friction
(MuJoCo's ``frictionloss``), an extra payload, torque limits.

How the model is built (MuJoCo's URDF import has defaults that would silently change
the "true" arm):

* visual and collision elements are dropped (no meshes to find, no contacts);
* fixed links are kept as bodies (``fusestatic="false"``) so frames exist by name, and
  ``balanceinertia`` is off: an inertia MuJoCo cannot accept is an error, not a
  silent change;
* joints locked in the :class:`~rac.robot.Robot` (for instance Panda's fingers) become
  fixed joints at the pose the Pinocchio model locked them in;
* URDF damping and friction are replaced by this plant's options (default 0), joint
  position limits are not enforced unless asked (the Pinocchio plant does not enforce
  them either; both report excursions), contacts are disabled.

At construction the compiled model is checked against Pinocchio (the robot's model with
the same payload and armature): M(q), C(q, q̇) q̇ and g(q) at ``check_states`` random
states must agree to ``check_rtol`` (relative to the largest entry), else
:class:`~rac.errors.PlantMismatchError`.

The plant steps MuJoCo at its own sub-period dt / ``substeps`` under the held τ
(written to ``qfrc_applied``). Its dynamics:

    (M(q) + B) q̈ + C(q, q̇) q̇ + g(q) = sat(τ) - D q̇ - τ_f

with the Coulomb torque τ_f by ``friction_model``:

* ``"frictionloss"`` (default): MuJoCo's ``frictionloss``, a soft constraint with
  |τ_f,i| ≤ f_i solved at each step (MuJoCo computation docs, "Constraint model",
  friction loss; its default solver impedance). Under a net torque below f a joint at rest
  creeps rather than sticks (Panda, f = 0.5 N m, net 0.2 N m: about 0.02 rad in 0.5 s,
  against 3.6 rad without friction). τ_f is not a function of q̇ alone (it depends on the
  other forces through the solver), so no regressor column reproduces it exactly: near
  q̇_i = 0 it differs from f_i tanh(q̇_i/ε) (measured on the Panda identification run of
  docs/update-laws.md: RMS 0.0055 N m, 11 % of f = 0.05 N m, on the moving joints).
* ``"smooth"``: τ_f,i = f_i tanh(q̇_i/ε) (ε = ``coulomb_eps``, default
  :data:`rac.robot.extra_columns.COULOMB_EPS` = 0.01 rad/s), the law the Coulomb column of
  :class:`rac.robot.extra_columns.ExtendedRegressor` models, applied as a generalised
  force inside every stage of MuJoCo's integrator (a ``mjcb_passive`` callback adding to
  ``qfrc_passive``), so that the regressor is exact for this plant. A smooth function of
  the state: no stiction (a joint under a net torque below f slides at ~ε). MuJoCo's
  passive callback is process-wide: the plant sets it around its own ``mj_step`` and
  ``mj_forward`` calls and restores the previous one after (so other models, compiled or
  stepped between, do not see it; do not step two such plants from two threads at once).

The armature enters MuJoCo's M as B = diag(b) (``dof_armature``, added by ``mj_crb``) and the
viscous damping as -D q̇ in ``qfrc_passive``, both exactly as the regressor's columns
(``tests/test_mujoco_plant.py`` checks q̈ against Pinocchio's ABA with the same terms).

Requires the optional extra ``mujoco`` (``pip install rac[mujoco]``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from .._checks import as_vector
from ..errors import PlantMismatchError, PlantOptionError, RobotLoadError
from ..robot import Robot
from ..robot.limits import TorqueLimiter, effort_limiter
from .pinocchio_plant import PinocchioPlant, payload_offset
from .plant import Plant, rate_limited

#: MuJoCo integrators by name (MuJoCo's ``mjtIntegrator``)
INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")

#: the plant's Coulomb friction models (``friction_model``, module docstring)
FRICTION_MODELS = ("frictionloss", "smooth")


def _smooth_coulomb(vadr: np.ndarray, f: np.ndarray, eps: float, identity: bool):
    """MuJoCo's mjcb_passive for a plant with smooth friction: qfrc_passive -= f tanh(q̇/ε) on its dofs.

    MuJoCo calls it at the end of ``mj_passive``, so in every stage of every integrator."""
    if identity:
        def passive(m, d):
            d.qfrc_passive[:] -= f * np.tanh(d.qvel / eps)
    else:
        def passive(m, d):
            d.qfrc_passive[vadr] -= f * np.tanh(d.qvel[vadr] / eps)
    return passive


#: the default integrator and MuJoCo steps per control period, chosen by measurement
#: (scripts/tools/mujoco_substeps.py, docs/performance.md): on the Panda 1 kHz run, one RK4 step
#: per 1 ms period stays within 1e-11 rad of a 10 µs RK4 reference (e_rms within 1e-9 relative)
#: at about a tenth of the cost of 10 sub-steps; Euler and implicitfast are 5-6x cheaper per period
#: but 1e-5 rad and a 2.5 % e_rms change away. A user's ``substeps``/``integrator`` is kept.
DEFAULT_INTEGRATOR, DEFAULT_SUBSTEPS = "RK4", 1


def _import_mujoco():
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - optional extra
        raise ImportError("the MuJoCo plant needs the optional extra: pip install 'rac[mujoco]'") from exc
    return mujoco


def _vector(value, n: int, name: str) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    a = np.full(n, float(a)) if a.ndim == 0 else as_vector(a, n, name)
    if not np.isfinite(a).all() or (a < 0).any():
        raise PlantOptionError(f"{name} must be finite and >= 0, got {a}")
    return a


def urdf_for_mujoco(robot: Robot) -> str:
    """The robot's URDF rewritten for MuJoCo's compiler (see the module docstring).

    Raises:
        RobotLoadError: the robot has no URDF file, or its URDF does not parse.
    """
    if robot.urdf_path is None or not robot.urdf_path.is_file():
        raise RobotLoadError(f"{robot.name}: the MuJoCo plant is built from a URDF file, and this robot has none")
    try:
        root = ET.fromstring(robot.urdf_path.read_text())
    except ET.ParseError as exc:
        raise RobotLoadError(f"{robot.urdf_path}: not valid XML: {exc}") from exc
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for e in root.findall("mujoco"):
        root.remove(e)
    model, data = robot.model, robot.data
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    kept = set(robot.joint_names)
    for j in root.findall("joint"):
        if j.get("type") == "fixed" or j.get("name") in kept:
            if j.get("type") == "continuous":
                j.set("type", "revolute")  # rac treats it as an unbounded angle; MuJoCo: a hinge
                lim = j.find("limit")
                if lim is not None:
                    lim.attrib.pop("lower", None)
                    lim.attrib.pop("upper", None)
            for tag in ("dynamics", "mimic"):
                for e in j.findall(tag):
                    j.remove(e)
            continue
        # a joint locked in the Pinocchio model: fixed at the pose Pinocchio locked it in
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        if not (model.existFrame(parent) and model.existFrame(child)):
            raise RobotLoadError(f"{robot.name}: cannot place locked joint {j.get('name')!r} (links missing)")
        rel = data.oMf[model.getFrameId(parent)].actInv(data.oMf[model.getFrameId(child)])
        j.set("type", "fixed")
        for tag in ("origin", "axis", "limit", "dynamics", "mimic", "calibration", "safety_controller"):
            for e in j.findall(tag):
                j.remove(e)
        rpy = pin.rpy.matrixToRpy(rel.rotation)
        ET.SubElement(j, "origin", {"xyz": " ".join(repr(float(v)) for v in rel.translation),
                                    "rpy": " ".join(repr(float(v)) for v in rpy)})
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", {"fusestatic": "false", "balanceinertia": "false", "discardvisual": "true",
                                   "inertiafromgeom": "false", "angle": "radian", "strippath": "false"})
    return ET.tostring(root, encoding="unicode")


class MuJoCoPlant(Plant):
    """The arm simulated by MuJoCo (see the module docstring).

    Args:
        robot: the robot whose URDF is compiled (its locked joints stay locked).
        armature: rotor inertia per joint (n,) or scalar, kg m².
        damping: joint viscous damping (n,) or scalar, N m s/rad.
        friction: Coulomb friction torque f (n,) or scalar, N m.
        friction_model: how the plant applies it, one of :data:`FRICTION_MODELS` (module docstring):
            ``"frictionloss"`` (default; MuJoCo's soft constraint) or ``"smooth"`` (f tanh(q̇/ε), the
            regressor's Coulomb column exactly).
        coulomb_eps: ε of the smooth model, rad/s (> 0; default 0.01, the regressor's).
        payload_mass: extra point mass (kg, > 0) at ``payload_com`` in ``payload_frame``.
        payload_frame: frame name (default: the model's last frame).
        payload_com: the point mass's position (3,), m, in ``payload_frame``'s coordinates
            (default: the frame's origin).
        substeps: MuJoCo steps per period in a sampled loop (sub-period dt / substeps); default
            :data:`DEFAULT_SUBSTEPS` (1, measured: see that constant). Stiff options (large
            damping, friction, a short control period of a stiff arm) may want more.
        integrator: one of :data:`INTEGRATORS` (default :data:`DEFAULT_INTEGRATOR`, ``"RK4"``).
        torque_limits: saturate τ at the URDF's effort limits (True), at given limits
            (scalar or (n,), N m), or not (False).
        torque_rate_limit: in a sampled loop, limit |τ̇_i| (N m/s; libfranka: 1000), applied by
            :meth:`advance` (:meth:`acceleration` then raises LimitError, :mod:`rac.sim.plant`).
        enforce_joint_limits: let MuJoCo enforce the URDF position limits (hard stops);
            default False (excursions are reported, as with the Pinocchio plant).
        check_states: number of random states for the load-time comparison (>= 1).
        check_rtol: tolerance of that comparison, relative to the largest entry of each
            quantity.
        seed: seed of the random check states.

    Attributes:
        mj_model, mj_data: MuJoCo's compiled model and data.
        reference: the :class:`~rac.sim.PinocchioPlant` with the same payload and
            armature, the model the MuJoCo one was checked against (its parameters
            are the true rigid-body parameters).
        check_errors: the largest relative differences found at load time
            (``{"M": ..., "bias": ..., "gravity": ...}``).
        last_applied_torque: (n,) the torque applied over the last :meth:`advance`.

    :meth:`rigid_body_dynamics` is None (the plant's dynamics are MuJoCo's, not a
    description of Pinocchio's): :func:`rac.simulate` calls :meth:`acceleration`.

    Raises:
        RobotLoadError: no URDF, or MuJoCo's compiler rejects it (say, a singular inertia).
        PlantMismatchError: MuJoCo's dynamics differ from Pinocchio's.
        PlantOptionError: a negative option, a negative payload or an unknown integrator.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        armature=0.0,
        damping=0.0,
        friction=0.0,
        friction_model: str = "frictionloss",
        coulomb_eps: float | None = None,
        payload_mass: float = 0.0,
        payload_frame: str | None = None,
        payload_com=None,
        substeps: int = DEFAULT_SUBSTEPS,
        integrator: str = DEFAULT_INTEGRATOR,
        torque_limits=False,
        torque_rate_limit=None,
        enforce_joint_limits: bool = False,
        check_states: int = 4,
        check_rtol: float = 1e-6,
        seed: int = 0,
    ):
        mujoco = _import_mujoco()
        self._mj = mujoco
        n = robot.nq
        self.n = n
        self.robot = robot
        self.joint_names = list(robot.joint_names)
        if int(substeps) != substeps or substeps < 1:
            raise PlantOptionError(f"substeps must be an integer >= 1, got {substeps}")
        self.substeps = int(substeps)
        if integrator not in INTEGRATORS:
            raise PlantOptionError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        self.integrator = integrator
        self.armature = _vector(armature, n, "armature")
        self.damping = _vector(damping, n, "damping")
        self.friction = _vector(friction, n, "friction")
        if friction_model not in FRICTION_MODELS:
            raise PlantOptionError(f"friction_model must be one of {', '.join(FRICTION_MODELS)}, "
                                   f"got {friction_model!r}")
        self.friction_model = friction_model
        if coulomb_eps is None:
            from ..robot.extra_columns import COULOMB_EPS

            coulomb_eps = COULOMB_EPS
        if not (np.isfinite(coulomb_eps) and coulomb_eps > 0):
            raise PlantOptionError(f"coulomb_eps (ε of f tanh(qd/ε)) must be > 0 rad/s, got {coulomb_eps}")
        self.coulomb_eps = float(coulomb_eps)
        if payload_mass < 0 or not np.isfinite(payload_mass):
            raise PlantOptionError(f"payload_mass must be >= 0 on the MuJoCo plant (it adds a body), "
                                   f"got {payload_mass}")
        self.payload_mass = float(payload_mass)
        self.payload_com = payload_offset(payload_com)
        self.reference = PinocchioPlant(robot, payload_mass=payload_mass, payload_frame=payload_frame,
                                        payload_com=self.payload_com,
                                        armature=self.armature)

        spec = mujoco.MjSpec.from_string(urdf_for_mujoco(robot))
        if payload_mass > 0:
            fname = payload_frame or robot.model.frames[len(robot.model.frames) - 1].name
            frm = robot.model.frames[robot.frame_id(fname)]
            jname = robot.model.names[frm.parentJoint]
            body = self._joint_body(spec, jname)
            # a rigidly attached child body: the point mass at payload_com in the frame (at the frame's
            # origin by default), placed in the joint's body (ipos/iquat set explicitly: the spec's
            # default "unset" ipos is not the body origin)
            pos = frm.placement.translation + frm.placement.rotation @ self.payload_com
            body.add_body(name="rac_payload", pos=np.array(pos), mass=self.payload_mass,
                          ipos=np.zeros(3), iquat=np.array([1.0, 0.0, 0.0, 0.0]), inertia=np.zeros(3),
                          explicitinertial=True)
        try:
            m = spec.compile()
        except ValueError as exc:
            raise RobotLoadError(f"{robot.name}: MuJoCo's compiler rejects the URDF (rac keeps inertias as they "
                                 f"are, balanceinertia off): {exc}") from exc
        names = [m.joint(i).name for i in range(m.njnt)]
        missing = [j for j in self.joint_names if j not in names]
        if missing or m.nv != n:
            raise PlantMismatchError(f"{robot.name}: MuJoCo's model has joints {names}, Pinocchio's "
                                     f"{self.joint_names} (missing in MuJoCo: {missing})")
        ids = [names.index(j) for j in self.joint_names]
        self._qadr = np.array([m.jnt_qposadr[i] for i in ids])
        self._vadr = np.array([m.jnt_dofadr[i] for i in ids])
        self._vv = np.ix_(self._vadr, self._vadr)  # M's rows and columns in model order (formed once)
        self._identity_dofs = bool(m.nv == n and (self._vadr == np.arange(n)).all())
        self._identity = self._identity_dofs and m.nq == n and bool((self._qadr == np.arange(n)).all())
        m.dof_armature[self._vadr] = self.armature
        m.dof_damping[self._vadr] = self.damping
        self._passive = None  # the mjcb_passive of the smooth friction model, set around this plant's calls
        if friction_model == "frictionloss":
            m.dof_frictionloss[self._vadr] = self.friction
        else:
            m.dof_frictionloss[:] = 0.0
            if self.friction.any():
                self._passive = _smooth_coulomb(self._vadr, self.friction.copy(), self.coulomb_eps,
                                                self._identity_dofs)
        m.opt.integrator = getattr(mujoco.mjtIntegrator, {"RK4": "mjINT_RK4", "Euler": "mjINT_EULER",
                                                          "implicit": "mjINT_IMPLICIT",
                                                          "implicitfast": "mjINT_IMPLICITFAST"}[integrator])
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if not enforce_joint_limits:
            m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
        self.enforce_joint_limits = bool(enforce_joint_limits)
        g_pin = np.array(robot.model.gravity.linear)
        m.opt.gravity[:] = g_pin
        self.mj_model, self.mj_data = m, mujoco.MjData(m)
        self._query = mujoco.MjData(m)  # for acceleration(), mass_matrix(), the checks
        self.limiter: TorqueLimiter | None = effort_limiter(n, torque_limits, self.effort_limits, torque_rate_limit)
        self.last_applied_torque: np.ndarray | None = None
        if int(check_states) != check_states or check_states < 1:
            raise PlantOptionError(f"check_states must be an integer >= 1, got {check_states}")
        self.check_errors = self._check_against_pinocchio(int(check_states), float(check_rtol), seed)

    # -- construction helpers ------------------------------------------------------------
    @staticmethod
    def _joint_body(spec, jname: str):
        for j in spec.joints:
            if j.name == jname:
                return j.parent
        raise PlantMismatchError(f"MuJoCo's model has no joint {jname!r}")

    def rigid_body_terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MuJoCo's M(q) (with armature) (n, n), C(q, q̇) q̇ + g(q) (n,) and g(q) (n,), model order.

        Evaluated on a separate MjData: queries never disturb the stepping state.
        """
        mj, m, d = self._mj, self.mj_model, self._query
        d.qpos[self._qadr] = q
        d.qvel[:] = 0.0
        mj.mj_forward(m, d)
        g = d.qfrc_bias[self._vadr].copy()
        d.qvel[self._vadr] = qd
        mj.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, M)
        M = M[np.ix_(self._vadr, self._vadr)]
        return M, d.qfrc_bias[self._vadr].copy(), g

    def _check_against_pinocchio(self, k: int, rtol: float, seed: int) -> dict:
        ref = self.reference.robot
        rng = np.random.default_rng(seed)
        worst = {"M": 0.0, "bias": 0.0, "gravity": 0.0}
        for _ in range(k):
            q = ref.random_configuration(rng, margin=0.05)
            qd = rng.uniform(-1.0, 1.0, self.n)
            M, bias, g = self.rigid_body_terms(q, qd)
            expect = {"M": ref.mass_matrix(q), "bias": pin.nonLinearEffects(ref.model, ref.data, q, qd).copy(),
                      "gravity": ref.gravity(q)}
            got = {"M": M, "bias": bias, "gravity": g}
            for key in worst:
                scale = max(np.abs(expect[key]).max(), 1e-9)
                err = float(np.abs(got[key] - expect[key]).max() / scale)
                worst[key] = max(worst[key], err)
                if not err <= rtol:
                    label = {"M": "M(q)", "bias": "C(q, qd) qd + g(q)", "gravity": "g(q)"}[key]
                    raise PlantMismatchError(
                        f"{self.robot.name}: MuJoCo's compiled model disagrees with Pinocchio's on {label} by "
                        f"{err:.2e} (relative, allowed {rtol:.0e}) at q = {np.array2string(q, precision=3)}; "
                        "MuJoCo's URDF import changed the arm (fused links, rebalanced inertias or lost "
                        "joints?), so it cannot be used as the true plant")
        return worst

    # -- Plant interface -----------------------------------------------------------------
    def _set(self, d, t, q, qd, tau):
        d.time = t
        if self._identity:  # plain slices (fancy indexing costs ~1 µs per array)
            d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, qd, tau
            return
        d.qpos[self._qadr] = q
        d.qvel[self._vadr] = qd
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._vadr] = tau

    def acceleration(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ (n,) from MuJoCo's forward dynamics under τ (effort-saturated if enabled), damping and friction.

        Raises:
            LimitError: the plant has a torque-rate limit, which acts only across the periods of
                :meth:`advance` (see :mod:`rac.sim.plant`).
        """
        if self.limiter is not None:
            if self.limiter.rate is not None:
                raise rate_limited(self)
            tau = self.limiter.saturate(tau)
        self._set(self._query, t, q, qd, tau)
        self._call(self._mj.mj_forward, self.mj_model, self._query)
        return self._query.qacc[self._vadr].copy()

    def _call(self, fn, *args) -> None:
        """``fn(*args)`` (a MuJoCo step or forward) with this plant's passive callback, if it has one."""
        if self._passive is None:
            fn(*args)
            return
        mj = self._mj
        previous = mj.get_mjcb_passive()
        mj.set_mjcb_passive(self._passive)
        try:
            fn(*args)
        finally:
            mj.set_mjcb_passive(previous)

    def advance(self, t: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at t + dt: ``substeps`` MuJoCo steps of dt / substeps under τ held (after the limits)."""
        if self.limiter is not None:
            tau = self.limiter.apply(tau, dt)
        self.last_applied_torque = np.array(tau, dtype=float)
        m, d = self.mj_model, self.mj_data
        m.opt.timestep = dt / self.substeps
        self._set(d, t, q, qd, tau)
        self._call(self._mj.mj_step, m, d, self.substeps)
        if self._identity:
            return d.qpos.copy(), d.qvel.copy()
        return d.qpos[self._qadr], d.qvel[self._vadr]  # (fancy indexing copies)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo's M(q) (n, n), armature included (on the query data)."""
        mj, m, d = self._mj, self.mj_model, self._query
        d.qpos[self._qadr] = q
        # the three stages M needs (of mj_fwdPosition's ten: ~40 % less): kinematics, com frames, CRB
        # (which adds dof_armature to qM)
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        mj.mj_crb(m, d)
        M = np.empty((m.nv, m.nv))
        mj.mj_fullM(m, d, M)
        if self._identity_dofs:  # MuJoCo's dofs are the model's joints, in order: M as it is
            return M
        return M[self._vv]

    def true_parameters(self, regressor) -> np.ndarray | None:
        """The checked rigid-body parameters (the reference plant's), None with armature; with a regressor
        that has the extra columns (``parameters_of_plant``), those with armature, damping and friction."""
        g = getattr(regressor, "parameters_of_plant", None)
        if g is not None:
            return np.asarray(g(self), dtype=float)
        return self.reference.true_parameters(regressor)

    def describe(self) -> dict:
        """JSON-ready options of this plant (for metrics.json)."""
        lst = lambda a: [float(v) for v in a]  # noqa: E731
        return {"kind": "mujoco", "integrator": self.integrator, "substeps": self.substeps,
                "armature": lst(self.armature), "damping": lst(self.damping), "friction": lst(self.friction),
                "friction_model": self.friction_model, "coulomb_eps": self.coulomb_eps,
                "payload_mass": self.payload_mass, "payload_com": self.payload_com.tolist(),
                "enforce_joint_limits": self.enforce_joint_limits,
                "torque_limits": None if self.limiter is None else self.limiter.to_dict(),
                "check_errors": self.check_errors}
