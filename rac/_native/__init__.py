"""rac's optional native core (C++ against Pinocchio's headers, nanobind bindings): a leaf.

pip builds it at install (``pip install -e ".[dev,native]"``: CMakeLists.txt, scikit-build-core)
(see docs/performance.md). Without it, everything runs in Python.

This package imports nothing of rac: it takes plain data (numbers, arrays, strings) and
Pinocchio models, never rac objects. What it offers:

* :func:`available`, :func:`unavailable_reason`, :func:`source_hash`, :func:`stale_reason`:
  whether the extension is built, loadable and built from this ``_core.cpp``.
* :class:`Code`: the codes the core's calls return, mirroring ``_core.cpp``'s ``enum Code``
  name for name (``tests/test_native.py`` checks both the source and the extension).
* :func:`model_arrays`: a fixed-base Pinocchio model as the plain arrays the core takes (a
  ValueError names a joint it does not implement).
* :func:`make_core`: the compiled ``Core`` from the fields of its ``CoreParams`` by name
  (:func:`model_struct`: a ``ModelArrays``, e.g. for ``Core.set_plant``). A core takes any
  number of joints: up to :data:`FIXED_MAX_JOINTS` its fixed-size path, above it (or with
  ``dynamic_size=True``) the same code with dynamic sizes.
* :func:`make_plant`: the compiled ``Plant`` (ABA with friction and a disturbance given as
  data, and its classical RK4 sub-steps) of a fixed-base model.

Two backends use it: :mod:`rac.controllers.adaptive.native`, which describes an
:class:`~rac.controllers.AdaptiveController` to it through its parts' ``native_spec()``, and
:mod:`rac.sim.native_plant`, which does the same for a :class:`~rac.sim.PinocchioPlant`.
"""

from __future__ import annotations

import enum
import hashlib
import importlib.util
from pathlib import Path
from typing import Mapping

import numpy as np

_BUILD = "build it with `pip install -e \".[native]\"` in rac's source tree (a C++17 compiler; docs/performance.md)"
_SOURCE = Path(__file__).with_name("_core.cpp")


def source_hash() -> str | None:
    """A digest of ``_core.cpp`` as it is now (None if the source is not shipped); the build
    compiles it into the extension, so an extension built from another version is refused."""
    try:
        return hashlib.sha256(_SOURCE.read_bytes()).hexdigest()[:16]
    except OSError:
        return None


def stale_reason(core, expected: str | None) -> str:
    """Why an imported extension does not match the source ("" when it does, or cannot be told)."""
    built = getattr(core, "source_hash", None)
    if expected is None or built == expected:
        return ""
    what = f"digest {built}" if built else "an older build, without a digest"
    return (f"the native extension was built from another version of rac/_native/_core.cpp ({what}; the source "
            f"now is {expected}); re{_BUILD}")


if importlib.util.find_spec(__name__ + "._core") is None:  # the compiled extension is optional
    _core = None
    IMPORT_ERROR = f"the native extension is not built; {_BUILD}"
else:
    try:  # (no `_core = None` before this line: `from . import` would return that attribute)
        from . import _core
    except ImportError as _exc:  # built for another Python or against other libraries
        _core = None
        IMPORT_ERROR = f"the native extension failed to load ({_exc}); re{_BUILD}"
    else:
        IMPORT_ERROR = stale_reason(_core, source_hash())  # e.g. after a pull, before a rebuild
        if IMPORT_ERROR:
            _core = None

#: Pinocchio joint model short names the native step implements, with its type codes
JOINT_CODES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2, "JointModelPX": 3, "JointModelPY": 4,
               "JointModelPZ": 5, "JointModelRevoluteUnaligned": 6, "JointModelPrismaticUnaligned": 7}


#: the bound of the native step's fixed-size path (NMAX in _core.cpp); above it, the dynamic-size path
FIXED_MAX_JOINTS = 16


def available() -> bool:
    """True when the extension is built and importable."""
    return _core is not None


def unavailable_reason() -> str:
    """Why the extension cannot be used ("" when it can)."""
    if _core is not None:
        return ""
    return IMPORT_ERROR or f"the native extension is not loaded; {_BUILD}"


class Code(enum.IntEnum):
    """What the core's ``step``, ``step_implicit``, ``rates`` and ``closed_loop`` return (``enum Code``)."""

    OK = 0  #: done
    SHAPE = 1  #: a vector of the wrong length
    NONFINITE = 2  #: a non-finite measurement q or q̇
    TOO_LARGE = 3  #: finite measurements whose sum overflows
    BAD_DT = 4  #: dt not a finite number > 0
    SINGULAR = 5  #: σ_min(J) below the controller's min_singular_value (``Core.smin`` holds it)
    BAD_TORQUE = 6  #: τ came out non-finite
    BAD_THETA = 7  #: θ̂ + dt θ̂̇ would be non-finite (θ̂ is left unchanged)
    BAD_INPUT = 8  #: a non-finite t or θ̂ (rates: any non-finite input)
    EFFORT = 9  #: τ computed and returned, but beyond an effort limit (the caller warns)


#: the core's kinds of task, path and weighting, by the names of CoreParams' ``task``, ``path`` and ``weighting``
KINDS = {"task": ("rows", "pose"), "path": ("circle", "fixed", "minimum_jerk", "fixed_pose"),
         "weighting": ("constant", "power", "exponential", "paper")}
_KIND_TYPES = {"task": "TaskKind", "path": "PathKind", "weighting": "WeightKind"}


def _se3_row(M) -> np.ndarray:
    return np.concatenate([np.asarray(M.rotation).reshape(9), np.asarray(M.translation)])


def model_arrays(model) -> dict:
    """A fixed-base Pinocchio model as the core's ``ModelArrays`` fields (plain arrays):
    ``joint_types`` (n,) codes of :data:`JOINT_CODES`, ``joint_axes`` (n, 3), ``joint_parents``
    (n,), ``joint_placements`` (n, 12) (rotation row by row, translation), ``gravity`` (3,),
    ``inertias`` (n, 10) and ``armature`` (n,). Raises ValueError naming the first joint the
    core does not implement."""
    n = model.njoints - 1
    types = np.zeros(n, dtype=np.int32)
    axes = np.zeros((n, 3))
    parents = np.zeros(n, dtype=np.int32)
    placements = np.zeros((n, 12))
    for i in range(1, model.njoints):
        j = model.joints[i]
        name = j.shortname()
        if name not in JOINT_CODES:
            raise ValueError(f"joint {model.names[i]!r} is a {name}; the native step implements only "
                             f"{', '.join(JOINT_CODES)} (revolute and prismatic joints)")
        if j.idx_v != i - 1 or j.nv != 1:
            raise ValueError(f"joint {model.names[i]!r} is not the {i - 1}-th single degree of freedom")
        code = JOINT_CODES[name]
        types[i - 1] = code
        if code < 6:
            axes[i - 1, code % 3] = 1.0
        else:
            axes[i - 1] = np.asarray(j.axis, dtype=float)
        parents[i - 1] = model.parents[i]
        placements[i - 1] = _se3_row(model.jointPlacements[i])
    return {"joint_types": types, "joint_axes": axes, "joint_parents": parents, "joint_placements": placements,
            "gravity": np.asarray(model.gravity.linear, dtype=float), "inertias": _inertia_rows(model),
            "armature": np.asarray(model.armature, dtype=float)}


def _inertia_rows(model) -> np.ndarray:
    """(n, 10): mass, lever (3) and the rotational inertia about the centre of mass as Pinocchio's
    Symmetric3 stores it (xx, yx, yy, zx, zy, zz), per joint body (as rac.robot.dynamics.inertia_rows,
    which this leaf may not import)."""
    rows = []
    for i in range(1, model.njoints):
        Y = model.inertias[i]
        I = np.asarray(Y.inertia)
        rows.append([Y.mass, *np.asarray(Y.lever), I[0, 0], I[1, 0], I[1, 1], I[2, 0], I[2, 1], I[2, 2]])
    return np.array(rows, dtype=float).reshape(-1, 10)


def model_struct(arrays: Mapping[str, np.ndarray]):
    """The extension's ``ModelArrays`` from :func:`model_arrays`' fields."""
    m = _require().ModelArrays()
    for name, value in arrays.items():
        setattr(m, name, value)
    return m


def make_core(params: Mapping[str, object]):
    """The compiled ``Core`` from CoreParams' fields by name (``_core.cpp`` documents each): ``model``
    as :func:`model_arrays` gives it, ``task``, ``path`` and ``weighting`` as names of :data:`KINDS`,
    the rest numbers and arrays. Raises ValueError for an unknown kind or arrays of the wrong sizes,
    AttributeError for an unknown field, RuntimeError if the extension is not available."""
    core = _require()
    P = core.CoreParams()
    for name, value in params.items():
        if name == "model":
            value = model_struct(value)
        elif name in KINDS:
            if value not in KINDS[name]:
                raise ValueError(f"the native core has no {name} {value!r} (it has {', '.join(KINDS[name])})")
            value = getattr(getattr(core, _KIND_TYPES[name]), value)
        setattr(P, name, value)
    return core.Core(P)


def _require():
    if _core is None:
        raise RuntimeError(unavailable_reason())
    return _core


#: the disturbances the native plant implements, by the ``kind`` of their ``native_spec()``
DISTURBANCE_KINDS = ("constant", "sinusoid", "series", "sum")


def disturbance_terms(spec) -> list:
    """A disturbance's ``native_spec()`` (None: none) as the core's ``DisturbanceTerm`` list (a sum's
    terms in order; constant: ``torque``; sinusoid: ``offset``, ``amplitude``, ``omega``, ``phase``;
    series: ``times``, ``torques``). ValueError for a kind the core does not implement."""
    if spec is None:
        return []
    kind = spec.get("kind")
    if kind == "sum":
        return [t for s in spec["terms"] for t in disturbance_terms(s)]
    core = _require()
    d = core.DisturbanceTerm()
    f = lambda name: np.ascontiguousarray(spec[name], dtype=float)  # noqa: E731
    if kind == "constant":
        d.kind, d.a = core.DisturbanceKind.constant, f("torque")
    elif kind == "sinusoid":
        d.kind, d.a, d.b, d.c, d.d = core.DisturbanceKind.sinusoid, f("offset"), f("amplitude"), f("omega"), f("phase")
    elif kind == "series":
        d.kind, d.times, d.values = core.DisturbanceKind.series, f("times"), f("torques")
    else:
        raise ValueError(f"the native plant has no disturbance {kind!r} (it has {', '.join(DISTURBANCE_KINDS)})")
    return [d]


def make_plant(model, friction, disturbance=None):
    """The compiled ``Plant`` of a fixed-base Pinocchio ``model`` (its inertias and armature as they are
    now, read through :func:`model_arrays`) with viscous ``friction`` (n,) and the disturbance whose
    ``native_spec()`` is ``disturbance`` (None: none; :func:`disturbance_terms`). Its ``advance`` is the
    plant's RK4 sub-steps, its ``acceleration`` q̈ (the friction is passed with each call). Raises
    ValueError for a joint or a disturbance the core does not implement or arrays of the wrong sizes,
    RuntimeError if the extension is not available."""
    core = _require()
    plant = core.Plant(model_struct(model_arrays(model)), np.asarray(friction, dtype=float))
    plant.set_disturbance(disturbance_terms(disturbance))
    return plant
