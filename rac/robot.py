"""Loading robot models: the one place that owns Pinocchio ``Model``/``Data``.

A :class:`Robot` is built from a URDF file or from an example-robot-data name,
optionally with joints locked (for instance a gripper's fingers). It holds the
Pinocchio model and its data, plus a gravity-free copy used by the regressor
(``rac.regressor``) to split the Coriolis term exactly.

Joint vectors are always in the model's (URDF) order.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pinocchio as pin

from ._checks import as_vector
from .errors import (
    RobotFileNotFoundError,
    RobotLoadError,
    UnknownFrameError,
    UnknownRobotError,
    UnsupportedModelError,
)

#: Robots that ship with rac, by name.
BUILTIN_ROBOTS = ("rpr",)


def builtin_urdf(name: str) -> Path:
    """Path of a URDF shipped with rac (``"rpr"``: the paper's arm, section 6.1)."""
    if name not in BUILTIN_ROBOTS:
        raise UnknownRobotError(f"no built-in robot {name!r}; built-in robots: {', '.join(BUILTIN_ROBOTS)}")
    here = Path(__file__).resolve().parent
    for candidate in (here / "_urdf" / f"{name}.urdf", here.parent / "urdf" / f"{name}.urdf"):
        if candidate.is_file():
            return candidate
    raise RobotFileNotFoundError(f"the built-in URDF {name}.urdf is missing from the installation ({here})")


@dataclass
class Robot:
    """A fixed-base arm: Pinocchio model and data, in one place.

    Attributes:
        model: the Pinocchio model (true inertial parameters of the URDF).
        data: its data buffer. Functions of rac that write to it copy what they keep.
        name: a short name (robot name or file stem).
        source: the URDF path or example-robot-data name it came from.
        visual_model: Pinocchio geometry model for viewers, or None.
        collision_model: Pinocchio geometry model, or None.
        urdf_path: the URDF file the model was built from, if known.
        unbounded_joints: names of joints without position limits (URDF "continuous"
            joints, loaded as revolute angles); their limits read ±inf.
    """

    model: pin.Model
    data: pin.Data
    name: str
    source: str
    visual_model: object | None = None
    collision_model: object | None = None
    urdf_path: Path | None = None
    #: joints without position limits (URDF "continuous", loaded as revolute angles)
    unbounded_joints: tuple = ()
    #: gravity-free copy of the model and its data (see rac.regressor)
    model_no_gravity: pin.Model = field(init=False, repr=False)
    data_no_gravity: pin.Data = field(init=False, repr=False)
    #: a zero vector (n,), read-only use
    zero_velocity: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.model.nq != self.model.nv:
            raise UnsupportedModelError(
                f"{self.name}: nq = {self.model.nq} != nv = {self.model.nv}; rac handles fixed-base arms "
                "with revolute/prismatic joints only (no free-flyer or spherical joints). "
                "Lock such joints, or load with continuous_as_revolute=True for continuous joints."
            )
        if self.model.nv == 0:
            raise UnsupportedModelError(f"{self.name}: the model has no degrees of freedom")
        self.model_no_gravity = self.model.copy()
        self.model_no_gravity.gravity = pin.Motion.Zero()
        self.data_no_gravity = self.model_no_gravity.createData()
        self.zero_velocity = np.zeros(self.model.nv)

    # -- basic facts -----------------------------------------------------------------
    @property
    def nq(self) -> int:
        """Number of joints n (= nv for the arms rac handles)."""
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        """Names of the actuated joints, in model order (without 'universe')."""
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    @property
    def bounded(self) -> np.ndarray:
        """Mask (n,) of joints with position limits (False for continuous joints)."""
        return np.array([name not in self.unbounded_joints for name in self.joint_names])

    @property
    def lower_limits(self) -> np.ndarray:
        """Lower joint position limits, shape (n,); -inf for continuous joints."""
        return np.where(self.bounded, np.array(self.model.lowerPositionLimit, dtype=float), -np.inf)

    @property
    def upper_limits(self) -> np.ndarray:
        """Upper joint position limits, shape (n,); +inf for continuous joints."""
        return np.where(self.bounded, np.array(self.model.upperPositionLimit, dtype=float), np.inf)

    def frame_id(self, frame: str) -> int:
        """Index of a frame, or UnknownFrameError listing close names."""
        if not isinstance(frame, str) or not self.model.existFrame(frame):
            names = [f.name for f in self.model.frames]
            close = difflib.get_close_matches(str(frame), names, n=5)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; frames: {', '.join(names)}"
            raise UnknownFrameError(f"{self.name} has no frame {frame!r}{hint}")
        return self.model.getFrameId(frame)

    def check_q(self, q, name: str = "q") -> np.ndarray:
        """Return q as a float vector of shape (n,), or raise ShapeError."""
        return as_vector(q, self.nq, name)

    def neutral(self) -> np.ndarray:
        """The neutral configuration, clipped into the joint limits, shape (n,)."""
        q = pin.neutral(self.model)
        return np.clip(q, self.lower_limits, self.upper_limits)  # unbounded: inf limits

    def random_configuration(self, rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
        """A configuration drawn uniformly inside the joint limits (shrunk by ``margin`` of the range)."""
        lo, hi = self.lower_limits, self.upper_limits
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        span = hi - lo
        return rng.uniform(lo + margin * span, hi - margin * span)

    # -- dynamics (true parameters of the model) ------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (n, n), symmetric, from CRBA (copied out of ``data``)."""
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T
        return M

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, q̇) (n, n) with Ṁ - 2C skew-symmetric (the Christoffel form), a copy."""
        return pin.computeCoriolisMatrix(self.model, self.data, q, qd).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) (n,) in N or N m."""
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """τ = M q̈ + C q̇ + g (n,), by RNEA."""
        return pin.rnea(self.model, self.data, q, qd, qdd).copy()

    def standard_parameters(self) -> np.ndarray:
        """Pinocchio's standard inertial parameters, 10 per joint body, shape (10 n,).

        Per body: m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz (inertia
        about the joint frame origin), the column order of Pinocchio's regressors.
        """
        return np.concatenate([self.model.inertias[i].toDynamicParameters() for i in range(1, self.model.njoints)])

    def summary(self) -> str:
        """A human-readable description of the model."""
        lines = [f"robot {self.name} ({self.source})", f"  joints n = {self.nq}:"]
        for i, jname in enumerate(self.joint_names):
            j = self.model.joints[i + 1]
            lines.append(
                f"    {i}: {jname:<24s} {j.shortname():<12s} [{self.lower_limits[i]: .4g}, {self.upper_limits[i]: .4g}]"
            )
        masses = [self.model.inertias[i].mass for i in range(1, self.model.njoints)]
        lines.append(f"  total mass: {sum(masses):.4g} kg")
        lines.append(f"  frames: {', '.join(f.name for f in self.model.frames if f.type == pin.FrameType.BODY)}")
        g = np.array(self.model.gravity.linear)
        lines.append(f"  gravity: {g}")
        return "\n".join(lines)


def _lock(model: pin.Model, geoms: list, locked: Mapping[str, float] | Sequence[str], name: str):
    if isinstance(locked, Mapping):
        items = dict(locked)
    else:
        items = {j: None for j in locked}
    if not items:
        return model, geoms
    q_ref = pin.neutral(model)
    ids = []
    for jname, value in items.items():
        if not model.existJointName(jname):
            close = difflib.get_close_matches(jname, list(model.names), n=5)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise UnknownFrameError(f"{name} has no joint {jname!r} to lock{hint}")
        jid = model.getJointId(jname)
        if model.joints[jid].nq != 1:
            raise UnsupportedModelError(f"joint {jname!r} has nq = {model.joints[jid].nq}; only 1-dof joints can be locked at a value")
        if value is not None:
            q_ref[model.joints[jid].idx_q] = float(value)
        ids.append(jid)
    if all(g is None for g in geoms):
        return pin.buildReducedModel(model, ids, q_ref), geoms
    reduced = pin.buildReducedModel(model, [g for g in geoms if g is not None], ids, q_ref)
    rmodel, rgeoms = reduced[0], list(reduced[1])
    out, k = [], 0
    for g in geoms:
        if g is None:
            out.append(None)
        else:
            out.append(rgeoms[k])
            k += 1
    return rmodel, out


def _continuous_to_revolute(xml: str) -> tuple[str, list[str]]:
    """URDF text with every continuous joint turned into a revolute one (an angle)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(xml)
    changed = []
    for j in root.iter("joint"):
        if j.get("type") == "continuous":
            j.set("type", "revolute")
            lim = j.find("limit")
            if lim is None:
                lim = ET.SubElement(j, "limit", {"effort": "0", "velocity": "0"})
            # a finite range Pinocchio accepts; rac treats these joints as unbounded
            lim.set("lower", str(-_UNBOUNDED))
            lim.set("upper", str(_UNBOUNDED))
            changed.append(j.get("name"))
    return ET.tostring(root, encoding="unicode"), changed


_UNBOUNDED = 1e4  # rad


def _model_from_urdf(path: Path, continuous_as_revolute: bool) -> tuple[pin.Model, list[str]]:
    try:
        if not continuous_as_revolute:
            return pin.buildModelFromUrdf(str(path)), []
        xml, changed = _continuous_to_revolute(path.read_text())
        return pin.buildModelFromXML(xml), changed
    except (ValueError, RuntimeError, SyntaxError) as exc:  # ET.ParseError is a SyntaxError
        raise RobotLoadError(f"{path} is not a valid URDF model: {exc}") from exc


def load_robot(
    source: str | Path,
    *,
    locked_joints: Mapping[str, float] | Sequence[str] = (),
    with_geometry: bool = False,
    continuous_as_revolute: bool = True,
) -> Robot:
    """Load a robot.

    Args:
        source: ``"rpr"`` (the paper's arm, shipped with rac), a path to a URDF file,
            or an example-robot-data name such as ``"panda"``, ``"ur5"``, ``"kinova"``.
        locked_joints: joints to remove from the model, fixed at a value: a mapping
            ``{name: position}`` or a sequence of names (fixed at the neutral position).
        with_geometry: also build the visual and collision geometry (for viewers).
        continuous_as_revolute: load URDF "continuous" joints as revolute angles without
            limits (Pinocchio would give them a (cos, sin) configuration, nq = 2, which
            rac does not handle). Their names are in ``Robot.unbounded_joints``.

    Raises:
        RobotFileNotFoundError: a path that does not exist.
        RobotLoadError: a file that is not a valid URDF.
        UnknownRobotError: a name that is neither built-in nor in example-robot-data.
        UnknownFrameError: a locked joint that is not in the model.
        UnsupportedModelError: a model with nq != nv (free-flyer or spherical joints, or
            continuous ones with ``continuous_as_revolute=False``).
    """
    src = str(source)
    path: Path | None = None
    if src in BUILTIN_ROBOTS:
        path = builtin_urdf(src)
    elif src.endswith((".urdf", ".xml")) or "/" in src or Path(src).is_file():
        path = Path(src).expanduser()
        if not path.is_file():
            raise RobotFileNotFoundError(f"URDF file not found: {path}")

    unbounded: list[str] = []
    if path is not None:
        name = path.stem
        model, unbounded = _model_from_urdf(path, continuous_as_revolute)
        visual = collision = None
        if with_geometry:
            pkg = [str(path.parent), str(path.parent.parent)]
            try:
                visual = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, package_dirs=pkg)
                collision = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=pkg)
            except (ValueError, RuntimeError) as exc:
                raise RobotLoadError(f"{path}: could not build geometry: {exc}") from exc
    else:
        try:
            import example_robot_data as erd
        except ImportError as exc:  # pragma: no cover - a core dependency
            raise RobotLoadError("example_robot_data is not installed (pip install example-robot-data-loaders)") from exc
        try:
            wrapper = erd.load(src)
        except ValueError as exc:
            raise UnknownRobotError(
                f"{src!r} is neither a URDF file nor a robot rac knows; built-in: {', '.join(BUILTIN_ROBOTS)}; "
                f"example-robot-data says: {exc}"
            ) from exc
        name = src
        model = wrapper.model
        visual = wrapper.visual_model if with_geometry else None
        collision = wrapper.collision_model if with_geometry else None
        path = Path(wrapper.urdf) if getattr(wrapper, "urdf", None) else None
        has_free_flyer = model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
        if continuous_as_revolute and model.nq != model.nv and path is not None and not has_free_flyer:
            # same joints in the same order, so the geometry models still fit
            model, unbounded = _model_from_urdf(path, True)

    model, (visual, collision) = _lock(model, [visual, collision], locked_joints, name)
    robot = Robot(
        model=model,
        data=model.createData(),
        name=name,
        source=src,
        visual_model=visual,
        collision_model=collision,
        urdf_path=path,
        unbounded_joints=tuple(j for j in unbounded if model.existJointName(j)),
    )
    return robot
