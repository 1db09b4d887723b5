"""Loading robot models: URDF files, example-robot-data names and the built-in RPR arm.

:func:`load_robot` turns a source (``"rpr"``, a URDF path, or an example-robot-data
name) into a :class:`rac.robot.Robot`, optionally with joints locked (for instance a
gripper's fingers) and URDF "continuous" joints loaded as unbounded angles.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Mapping, Sequence

import pinocchio as pin

from ..errors import RobotFileNotFoundError, RobotLoadError, UnknownFrameError, UnknownRobotError, UnsupportedModelError
from .model import Robot

#: Robots that ship with rac, by name.
BUILTIN_ROBOTS = ("rpr",)


def builtin_urdf(name: str) -> Path:
    """Path of a URDF shipped with rac (``"rpr"``: the paper's arm, section 6.1)."""
    if name not in BUILTIN_ROBOTS:
        raise UnknownRobotError(f"no built-in robot {name!r}; built-in robots: {', '.join(BUILTIN_ROBOTS)}")
    here = Path(__file__).resolve().parent.parent  # the rac package
    for candidate in (here / "_urdf" / f"{name}.urdf", here.parent / "urdf" / f"{name}.urdf"):
        if candidate.is_file():
            return candidate
    raise RobotFileNotFoundError(f"the built-in URDF {name}.urdf is missing from the installation ({here})")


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
            raise UnsupportedModelError(f"joint {jname!r} has nq = {model.joints[jid].nq}; "
                                        "only 1-dof joints can be locked at a value")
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
    if not isinstance(source, (str, Path)) or not str(source):
        raise RobotLoadError(f"source must be a robot name or a URDF path (a non-empty str or Path), got {source!r}")
    if isinstance(locked_joints, (str, bytes)):  # a single name would be iterated letter by letter
        raise RobotLoadError(f"locked_joints must be a list of joint names or a {{name: position}} mapping, "
                             f"got the string {locked_joints!r}; write [{locked_joints!r}]")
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
            raise RobotLoadError("example_robot_data is not installed "
                                 "(pip install example-robot-data-loaders)") from exc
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
