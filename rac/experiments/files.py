"""Experiment files: one run described completely in TOML, read into an :class:`ArmConfig`.

:func:`load` reads a file into the frozen :class:`~rac.experiments.arm.ArmConfig` (vary it
with :func:`dataclasses.replace`); :func:`dumps` writes a config back, every field present
(``rac run`` writes the resolved one as ``experiment.toml``, which reruns the run exactly).
:data:`SCHEMA` maps each file key (``table.key``) to its ArmConfig field, type and allowed
range; ``docs/experiment-files.md`` is generated from it (:func:`schema_markdown`, a test
keeps the page in step). A bad file fails with one line naming the file, the line and the key::

    exp.toml:7: controller.K_r_scale: must be > 0, got -1.0

TOML has no null: an optional setting that is off is the string ``"none"`` (``rate = "none"``:
the continuous ODE). Relative URDF paths are relative to the file.
"""

from __future__ import annotations

import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

from .arm import ArmConfig, ExperimentConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

FORMAT = "rac.experiment/1"


class ExperimentFileError(ExperimentConfigError):
    """An experiment file (or a sweep override) has an unknown key, a wrong type or an impossible value."""


@dataclass(frozen=True)
class Key:
    """One key of an experiment file.

    Attributes:
        key: dotted file key (``"controller.K_r_scale"``; top-level keys have no dot).
        field: the :class:`ArmConfig` field it sets.
        kind: ``"str"``, ``"float"``, ``"int"``, ``"bool"``, ``"floats"`` (list of numbers) or
            ``"strs"`` (list of strings).
        optional: ``"none"`` is allowed (the field's None).
        check: ``"positive"`` (> 0), ``"nonnegative"`` (>= 0), ``"nonzero"`` or None.
        choices: the allowed strings (a str key), or None for any.
        extra: another string a numeric key takes (``w_max = "safe"``).
        doc: one line for the schema page (units).
        length: the number of values a ``"floats"`` key takes (None: any).
    """

    key: str
    field: str
    kind: str
    doc: str
    optional: bool = False
    check: str | None = None
    choices: tuple | None = None
    extra: str | None = None
    length: int | None = None


def _schema() -> tuple[Key, ...]:
    from ..sim import METHODS
    from . import arm

    return (
        Key("duration", "duration", "float", "simulated time, s (default 4; rpr: the paper's 10)", optional=True,
            check="positive"),
        Key("rate", "rate", "float", "sampled loop rate, Hz; \"none\": the continuous closed loop (ODE)",
            optional=True, check="positive"),
        Key("seed", "seed", "int", "seed of the measurement noise", check="nonnegative"),
        Key("robot.name", "robot", "str", "example-robot-data name (panda, ur5, kinova...), \"rpr\", or a URDF "
            "path (relative to the file)"),
        Key("robot.frame", "frame", "str", "controlled frame (default: the known arm's)", optional=True),
        Key("robot.locked_joints", "locked_joints", "strs", "joints locked at neutral (default: the known arm's)",
            optional=True),
        Key("robot.q0", "q0", "floats", "start configuration, rad or m (default: the known arm's, else neutral)",
            optional=True),
        Key("task.kind", "task", "str", "task space (default position; rpr: planar)", choices=arm.TASKS,
            optional=True),
        Key("path.kind", "path", "str", "desired path from x(q0)", choices=arm.PATHS),
        Key("path.radius", "radius", "float", "circle radius, m (default 0.1; rpr: 0.2)", check="positive",
            optional=True),
        Key("path.period", "period", "float", "circle period, s (default 4; rpr: 5)", check="positive",
            optional=True),
        Key("path.center", "center", "floats", "circle centre, m (default x(q0) - radius along x; rpr: the paper's)",
            optional=True),
        Key("path.displacement", "displacement", "floats", "line/minjerk goal - start, m"),
        Key("path.move_time", "move_time", "float", "line/minjerk time, s", check="positive"),
        Key("controller.law", "law", "str", "update law of theta_hat (what this rac's AdaptiveController offers)"),
        Key("controller.law_k_p", "law_k_p", "float", "composite/concurrent: prediction-error weight k_p",
            check="positive"),
        Key("controller.law_k_c", "law_k_c", "float", "concurrent: history-stack weight k_c", check="positive"),
        Key("controller.law_stack", "law_stack", "int", "concurrent: history-stack size", check="positive"),
        Key("controller.law_filter_order", "law_filter_order", "int", "composite/concurrent: 1 or 2 filters on "
            "the regressor pair (2: less noise from qdot)", check="positive"),
        Key("controller.columns", "columns", "strs", "extra regressor columns: armature, viscous, coulomb"),
        Key("controller.K_r_scale", "kr", "float", "K_r = K_r_scale M(q0), 1/s (eq. (18))", check="positive"),
        Key("controller.Gamma_inv", "gamma_inv", "float", "Gamma^-1 = Gamma_inv I (eq. (22))", check="positive"),
        Key("controller.gamma", "gamma", "float", "gamma of eq. (9), 1/s", check="positive"),
        Key("controller.lam", "lam", "float", "lambda of eq. (9)", check="nonzero"),
        Key("controller.weighting", "weighting", "str", "w_t: section 6.6's or constant 1",
            choices=("paper", "constant")),
        Key("controller.w_max", "w_max", "float", "cap on w_t: \"safe\" (rac.safe_w_max for the rate), a number "
            "or \"none\"", optional=True, check="positive", extra="safe"),
        Key("controller.update", "update", "str", "sampled theta_hat update", choices=arm.UPDATES),
        Key("controller.singular", "singular", "str", "near a singular J: stop or damp", choices=("raise", "damped")),
        Key("controller.theta_scale", "theta_scale", "float", "theta_hat(0) = theta_scale x the URDF's base "
            "parameters"),
        Key("controller.adapt", "adapt", "bool", "false freezes theta_hat (non-adaptive baseline)"),
        Key("controller.theta_bar", "theta_bar", "float", "eq. (23) sigma-modification bound (inf: off)",
            check="positive"),
        Key("controller.sigma0", "sigma0", "float", "eq. (23) sigma_0", check="nonnegative"),
        Key("controller.anti_windup", "anti_windup", "bool", "with limits, freeze theta_hat while tau is clipped"),
        Key("objective.kind", "objective", "str", "null-space objective H (default quadratic; rpr: paper)",
            choices=arm.OBJECTIVES, optional=True),
        Key("objective.weight", "objective_weight", "float", "its weight w", check="positive"),
        Key("plant.kind", "plant", "str", "the simulated (true) arm", choices=arm.PLANTS),
        Key("plant.payload", "payload", "float", "extra point mass at the frame, kg", check="nonnegative"),
        Key("plant.payload_com", "payload_com", "floats", "where that mass is: [x, y, z] in the frame's "
            "coordinates, m", length=3),
        Key("plant.armature", "armature", "float", "rotor inertia, kg m^2", check="nonnegative"),
        Key("plant.damping", "damping", "float", "joint viscous damping, N m s/rad", check="nonnegative"),
        Key("plant.friction", "friction", "float", "Coulomb friction, N m (mujoco only)", check="nonnegative"),
        Key("plant.friction_model", "friction_model", "str", "how mujoco applies it: its frictionloss "
            "constraint or f tanh(qdot/0.01)", choices=arm.FRICTION_MODELS),
        Key("plant.torque_limits", "torque_limits", "bool", "saturate tau at the URDF effort limits"),
        Key("plant.torque_rate_limit", "torque_rate_limit", "float", "torque-rate limit, N m/s (sampled loops)",
            optional=True, check="positive"),
        Key("plant.substeps", "substeps", "int", "plant steps per sample period; \"none\": the plant's default",
            optional=True, check="positive"),
        Key("noise.q_std", "noise_q", "float", "std of the noise on the q the controller reads, rad",
            check="nonnegative"),
        Key("noise.qd_std", "noise_qd", "float", "std of the noise on the qdot it reads, rad/s", check="nonnegative"),
        Key("integrator.method", "method", "str", "ODE method (continuous loop)", choices=tuple(METHODS)),
        Key("integrator.rtol", "rtol", "float", "relative tolerance", check="positive"),
        Key("integrator.atol", "atol", "float", "absolute tolerance", check="positive"),
        Key("integrator.output_period", "output_period", "float", "ODE output period, s", check="positive"),
    )


SCHEMA: tuple[Key, ...] = _schema()
_BY_KEY = {k.key: k for k in SCHEMA}
_BY_FIELD = {k.field: k for k in SCHEMA}
#: tables the loader knows besides the schema's (read by other readers: the sweep's)
OTHER_TABLES = ("sweep",)


def _leaf_aliases() -> dict[str, str]:
    """Bare names that denote one file key: the key's last part where unique (``payload``), and
    every ArmConfig field name (``kr``)."""
    count: dict[str, list[str]] = {}
    for k in SCHEMA:
        count.setdefault(k.key.rsplit(".", 1)[-1], []).append(k.key)
    out = {leaf: keys[0] for leaf, keys in count.items() if len(keys) == 1}
    for k in SCHEMA:
        out.setdefault(k.field, k.key)
    return out


ALIASES = _leaf_aliases()


def canonical_key(name: str) -> str | None:
    """The file key ``name`` denotes (a dotted key, or a unique bare name such as ``payload``), or None."""
    return name if name in _BY_KEY else ALIASES.get(name)


def line_of(text: str, key: str) -> int | None:
    """The 1-based line of ``key`` (dotted, ``table.name``) in TOML source ``text``, or None.

    tomllib gives no positions; this follows ``[table]`` headers and ``name =`` / ``table.name =``
    assignments, which is what experiment files use.
    """
    table, _, name = key.rpartition(".")
    current = ""
    header = re.compile(r"^\s*\[\s*([A-Za-z0-9_.\-\s\"']+?)\s*\]\s*(#.*)?$")
    for i, line in enumerate(text.splitlines(), 1):
        m = header.match(line)
        if m:
            current = re.sub(r"\s+", "", m.group(1))
            if current == key:
                return i
            continue
        m = re.match(r"^\s*([A-Za-z0-9_.\-]+)\s*=", line)
        if m:
            full = f"{current}.{m.group(1)}" if current else m.group(1)
            if full == key or (not table and not current and m.group(1) == name):
                return i
    return None


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def convert(key: Key, value, where: str = "") -> object:
    """The ArmConfig value for file value ``value`` of ``key``; ExperimentFileError (prefixed by
    ``where``) for a wrong type or an impossible value."""
    pre = f"{where}{key.key}: "

    def bad(what: str):
        return ExperimentFileError(f"{pre}{what}, got {_show(value)}")

    if isinstance(value, str) and value == "none" and key.optional:
        return None
    if key.extra is not None and value == key.extra:
        return value
    if key.kind == "str":
        if not isinstance(value, str):
            raise bad("must be a string" + (f" ({', '.join(key.choices)})" if key.choices else ""))
        if key.choices is not None and value not in key.choices:
            raise bad(f"must be one of {', '.join(key.choices)}")
        return value
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise bad("must be true or false")
        return value
    if key.kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            raise bad("must be an integer" + (' or "none"' if key.optional else ""))
        _check_range(key, value, bad)
        return value
    if key.kind == "float":
        if not _is_number(value):
            alts = [f'"{key.extra}"'] if key.extra else []
            alts += ['"none"'] if key.optional else []
            raise bad("must be a number" + (f" or {' or '.join(alts)}" if alts else ""))
        value = float(value)
        if math.isnan(value):
            raise bad("must be a number, not nan")
        _check_range(key, value, bad)
        return value
    if key.kind in ("floats", "strs"):
        value = list(value) if isinstance(value, tuple) else value  # a Python caller's tuple is a list
        ok = _is_number if key.kind == "floats" else (lambda v: isinstance(v, str))
        if not isinstance(value, list) or not all(ok(v) for v in value):
            raise bad("must be a list of " + ("numbers" if key.kind == "floats" else "strings"))
        if key.kind == "floats":
            if not all(math.isfinite(v) for v in value):
                raise bad("must be finite numbers")
            if key.length is not None and len(value) != key.length:
                raise bad(f"must be a list of {key.length} numbers")
            return tuple(float(v) for v in value)
        return tuple(value)
    raise AssertionError(key.kind)  # pragma: no cover


def _check_range(key: Key, v, bad) -> None:
    if key.check == "positive" and not v > 0:
        raise bad("must be > 0")
    if key.check == "nonnegative" and not v >= 0:
        raise bad("must be >= 0")
    if key.check == "nonzero" and v == 0:
        raise bad("must be nonzero")
    if key.kind == "float" and key.key not in ("controller.theta_bar",) and math.isinf(v):
        raise bad("must be finite")


def _show(v) -> str:
    return json.dumps(v) if isinstance(v, (str, list, bool)) else repr(v)


def _flatten(doc: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in doc.items():
        full = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, full + "."))
        else:
            out[full] = v
    return out


def parse(text: str, source: str = "<string>", base_dir: str | Path | None = None,
          overrides: dict | None = None) -> ArmConfig:
    """An ArmConfig from TOML ``text`` (``source`` names it in errors; relative URDF paths are
    resolved against ``base_dir``); ``overrides`` ({file key or bare name: value}) are applied on top."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentFileError(f"{source}: not valid TOML: {exc}") from None
    return from_dict(doc, source=source, text=text, base_dir=base_dir, overrides=overrides)


def from_dict(doc: dict, source: str = "<dict>", text: str = "", base_dir: str | Path | None = None,
              overrides: dict | None = None) -> ArmConfig:
    """An ArmConfig from a parsed experiment document (nested tables as in the file)."""
    for t in OTHER_TABLES:
        doc = {k: v for k, v in doc.items() if k != t}

    def where(key: str) -> str:
        line = line_of(text, key) if text else None
        return f"{source}:{line}: " if line else f"{source}: "

    fmt = doc.pop("format", FORMAT) if isinstance(doc.get("format"), str) else FORMAT
    if fmt != FORMAT:
        raise ExperimentFileError(f"{where('format')}format: {fmt!r} is not {FORMAT!r}")
    values: dict = {}
    for key, v in _flatten(doc).items():
        spec = _BY_KEY.get(key)
        if spec is None:
            hint = _suggest(key)
            raise ExperimentFileError(f"{where(key)}{key}: unknown key{hint}")
        values[spec.field] = convert(spec, v, where(key))
    for name, v in (overrides or {}).items():
        key = canonical_key(name)
        if key is None:
            raise ExperimentFileError(f"{name}: unknown key{_suggest(name)}")
        values[_BY_KEY[key].field] = convert(_BY_KEY[key], v, "")
    if "robot" in values and base_dir is not None:
        values["robot"] = _robot_path(values["robot"], Path(base_dir))
    try:
        return ArmConfig(**values)
    except ExperimentConfigError as exc:  # a value impossible in combination: find the key it names
        msg = str(exc)
        field = re.match(r"[A-Za-z_]+", msg)
        spec = _BY_FIELD.get(field.group(0)) if field else None
        if spec is not None:
            msg = f"{spec.key}{msg[len(spec.field):]}" if msg[len(spec.field):len(spec.field) + 1] in " /(" else msg
            raise ExperimentFileError(f"{where(spec.key)}{msg}") from None
        raise ExperimentFileError(f"{source}: {msg}") from None


def _robot_path(name: str, base: Path) -> str:
    """A URDF path relative to the file's directory, made absolute; a robot name as is."""
    p = Path(name).expanduser()
    looks_like_file = p.suffix.lower() in (".urdf", ".xml") or "/" in name
    if looks_like_file and not p.is_absolute() and (base / p).exists():
        return str((base / p).resolve())
    return name


def _suggest(key: str) -> str:
    import difflib

    near = difflib.get_close_matches(key, list(_BY_KEY) + list(ALIASES), n=1)
    return f" (did you mean {near[0]}?)" if near else ""


def load(path: str | Path, overrides: dict | None = None) -> ArmConfig:
    """Read the experiment file at ``path`` into an ArmConfig (frozen; vary it with :func:`dataclasses.replace`).

    Raises:
        ExperimentFileError: an unknown key, a wrong type or an impossible value (one line:
            ``file:line: key: what``); FileNotFoundError for a missing file.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        from ..errors import ArgumentError

        raise ArgumentError(f"experiment file {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ExperimentFileError(f"{p}: cannot read it ({exc})") from None
    return parse(text, source=str(p), base_dir=p.parent, overrides=overrides)


def to_document(cfg: ArmConfig) -> dict:
    """The experiment file's tables for ``cfg`` (every schema key; None as ``"none"``)."""
    doc: dict = {"format": FORMAT}
    for k in SCHEMA:
        v = getattr(cfg, k.field)
        if v is None:
            v = "none"
        elif isinstance(v, tuple):
            v = list(v)
        table, _, name = k.key.rpartition(".")
        (doc.setdefault(table, {}) if table else doc)[name] = v
    return doc


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # shortest repr: reads back to the same double
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string (JSON's escapes are TOML's)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(cfg: ArmConfig, header: str | None = None) -> str:
    """The TOML text of ``cfg``, every key present; ``parse(dumps(cfg)) == cfg``.

    A writer of our own (scalars and flat lists in one level of tables) instead of tomli-w:
    ``rac run`` needs it and the base package should not depend on a TOML writer.
    """
    doc = to_document(cfg)
    lines = [f"# {line}" for line in (header or "").splitlines()]
    lines += [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    docs = {k.key: k.doc for k in SCHEMA}
    for table, body in doc.items():
        if isinstance(body, dict):
            lines += ["", f"[{table}]"]
            lines += [f"{k} = {_toml_value(v)}  # {docs[f'{table}.{k}']}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


def resolved_text(cfg: ArmConfig, header: str | None = None) -> str:
    """:func:`dumps` of the resolved config (the known arm's frame, q0, locked joints filled in)."""
    return dumps(cfg.resolved(), header)


#: keys added after experiments were first hashed, with their defaults: a key at its default is left out
#: of the hash, so the experiments (and the sweep points) of before keep their keys and resume
HASH_NEUTRAL_DEFAULTS = {"plant.friction_model": "frictionloss", "controller.law_filter_order": 1}


def experiment_hash(cfg: ArmConfig) -> str:
    """A 16-hex-digit key of the resolved experiment (sha256 of its canonical JSON, without the keys of
    :data:`HASH_NEUTRAL_DEFAULTS` at their defaults)."""
    import hashlib

    doc = to_document(cfg.resolved())
    for key, default in HASH_NEUTRAL_DEFAULTS.items():
        table, _, name = key.rpartition(".")
        if doc.get(table, {}).get(name, default) == default:
            doc.get(table, {}).pop(name, None)
    blob = json.dumps(doc, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def schema_markdown() -> str:
    """The key table of ``docs/experiment-files.md`` (generated; a test compares the page with it)."""
    defaults = ArmConfig()
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for k in SCHEMA:
        kind = {"floats": "list of numbers", "strs": "list of strings", "float": "number", "int": "integer",
                "str": "string", "bool": "boolean"}[k.kind]
        if k.choices:
            kind = " / ".join(f'`"{c}"`' for c in k.choices)
        if k.check:
            kind += {"positive": ", > 0", "nonnegative": ", >= 0", "nonzero": ", != 0"}[k.check]
        if k.optional:
            kind += ' or `"none"`'
        if k.extra:
            kind += f' or `"{k.extra}"`'
        default = getattr(defaults, k.field)
        default = list(default) if isinstance(default, tuple) else default
        shown = "`\"none\"`" if default is None else f"`{_toml_value(default)}`"
        rows.append(f"| `{k.key}` | {kind} | {shown} | {k.doc.replace('|', '/')} |")
    return "\n".join(rows) + "\n"


def with_values(cfg: ArmConfig, **changes) -> ArmConfig:
    """:func:`dataclasses.replace` by file key or bare name (``replace(cfg, **{"plant.payload": 1.0})``),
    each value checked as a file value is."""
    return from_dict(to_document(cfg), overrides=changes)


__all__ = ["SCHEMA", "Key", "ExperimentFileError", "load", "parse", "from_dict", "dumps", "resolved_text",
           "experiment_hash", "schema_markdown", "canonical_key", "line_of", "with_values"]
