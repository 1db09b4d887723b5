"""Sweeps: one experiment file, many points (grids × random draws), run on Dask distributed.

A :class:`Sweep` is the cartesian product of its named cases (each a set of file values: a
controller and its gains, say), its grids (``controller.K_r_scale=50,100,200``)
times ``n_random`` joint draws of its random keys (``theta_scale=U(0,1.2)x100``, drawn from
``numpy.random.default_rng(seed)``). :func:`points` turns a base :class:`ArmConfig` and a sweep
into :class:`Point` s, each a resolved experiment (a plain dict: what crosses the wire) keyed
by :func:`rac.experiments.files.experiment_hash`. :func:`run_point` is the pure task
(experiment in, one table row out; it never raises); :func:`run_sweep` runs the points not
already finished in ``out/results.parquet`` on a Dask cluster (a ``LocalCluster`` of
processes with one thread each by default, or a user's scheduler) and writes the table
(:mod:`.sweep_report` writes the summary and plots).

Each worker process loads a robot's model once (:func:`cached_model`) and reuses it for every
point; Pinocchio's ``Data`` and MuJoCo's objects never leave the worker.
"""

from __future__ import annotations

import itertools
import math
import os
import re
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import NativeFallbackWarning, RacError
from .arm import ArmConfig, build, execute, load_model
from .files import SCHEMA, ExperimentFileError, canonical_key, convert, experiment_hash, from_dict, to_document

#: a point's outcome: the run finished / diverged (partial metrics) / was refused at set-up (a
#: RacError: not redundant, singular start...) / failed (an unexpected exception, a lost worker)
STATUSES = ("ok", "diverged", "refused", "error")
#: statuses a rerun does not run again ("error" may be transient: a killed worker)
FINISHED = ("ok", "diverged", "refused")
#: the metric columns of a row (NaN where a run has none)
METRICS = ("e_rms", "e_max", "e_final", "tau_max", "tau_rate_max", "theta_error_initial", "theta_error_final",
           "theta_rel_error_final", "position_excursion", "velocity_excursion", "effort_excursion",
           "joint_limit_violations", "diverged_t", "wall_time_s", "point_time_s")
#: which implementation ran a point's controller step and plant ("native", "python"; "" if none)
BACKENDS = ("controller_backend", "plant_backend")
_BY_KEY = {k.key: k for k in SCHEMA}
_RANDOM = re.compile(r"^(U|N)\(\s*([^,()]+)\s*,\s*([^,()]+)\s*\)\s*x\s*(\d+)$")
_BALL = re.compile(r"^Ball\(\s*([^,()]+)\s*\)\s*x\s*(\d+)$")


class SweepSpecError(ExperimentFileError):
    """A sweep specification (``--grid``, ``--random``, a ``[sweep]`` table) is malformed."""


@dataclass(frozen=True)
class Random:
    """A random key: ``dist`` ``"U"`` (uniform on [a, b)), ``"N"`` (normal, mean a, std b) or, for a
    key of three numbers (``payload_com``), ``"Ball"`` (uniform in the ball of radius a about 0)."""

    key: str
    dist: str
    a: float
    b: float

    def spec(self) -> str:
        return f"Ball({self.a:g})" if self.dist == "Ball" else f"{self.dist}({self.a:g},{self.b:g})"

    def draw(self, rng: np.random.Generator):
        """One value: a float, or for ``Ball`` a list [x, y, z] (a normal direction, radius a·u^(1/3))."""
        if self.dist == "U":
            return float(rng.uniform(self.a, self.b))
        if self.dist == "N":
            return float(rng.normal(self.a, self.b))
        d = rng.normal(size=3)
        r = self.a * rng.uniform() ** (1.0 / 3.0)
        return [float(v) for v in r * d / np.linalg.norm(d)]


@dataclass(frozen=True)
class Sweep:
    """Grids (file key, values) × ``n_random`` draws of ``randoms``, drawn with ``seed``.

    ``cases`` ((name, {file key: value}), ...): named sets of values; when there are any, the
    first grid is the pseudo-key ``"case"`` over their names (a ``case`` column in the table).
    """

    grids: tuple = ()
    randoms: tuple = ()
    n_random: int = 0
    seed: int = 0
    cases: tuple = ()

    @property
    def keys(self) -> list[str]:
        return [k for k, _ in self.grids] + [r.key for r in self.randoms]

    def size(self) -> int:
        return math.prod(len(v) for _, v in self.grids) * max(self.n_random, 1 if not self.randoms else 0)


def _convert(key: str, value, what: str):
    try:
        return convert(_BY_KEY[key], value, f"{what}: ")
    except SweepSpecError:
        raise
    except ExperimentFileError as exc:
        raise SweepSpecError(str(exc)) from None


def _value(tok: str):
    from .files import tomllib

    tok = tok.strip()
    try:
        return tomllib.loads(f"v = {tok}")["v"]
    except tomllib.TOMLDecodeError:
        return tok  # a bare word: a string (mujoco, circle)


def _key(name: str, what: str) -> str:
    from .files import _suggest

    key = canonical_key(name.strip())
    if key is None:
        raise SweepSpecError(f"{what}: unknown key {name.strip()!r}{_suggest(name.strip())}")
    return key


def parse_grid(spec: str, what: str = "--grid") -> tuple[str, tuple]:
    """``"key=v1,v2,..."`` -> (file key, values checked as file values)."""
    name, eq, rest = spec.partition("=")
    what = f"{what} {spec}"
    if not eq or not name.strip() or not rest.strip():
        raise SweepSpecError(f"{what}: expected KEY=V1,V2,... (e.g. controller.K_r_scale=50,100,200)")
    key = _key(name, what)
    values = [_value(t) for t in _top_level_split(rest)]
    if _BY_KEY[key].kind in ("floats", "strs") and not any(isinstance(v, list) for v in values):
        raise SweepSpecError(f"{what}: {key} takes a list, so each grid value is one in brackets "
                             f"(e.g. {key}=[0,0,0],[0,0,0.05])")
    return _grid_values(key, values, what)


def _top_level_split(text: str) -> list[str]:
    """``"1,[2,3],4"`` -> ``["1", "[2,3]", "4"]``: split on the commas outside brackets."""
    out, depth, tok = [], 0, ""
    for ch in text:
        depth += {"[": 1, "]": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            out.append(tok)
            tok = ""
        else:
            tok += ch
    return out + [tok]


def _grid_values(key: str, values: list, what: str) -> tuple[str, tuple]:
    if not values:
        raise SweepSpecError(f"{what}: no values")
    out = tuple(_convert(key, v, what) for v in values)
    if len(set(map(repr, out))) != len(out):
        raise SweepSpecError(f"{what}: a value is repeated")
    return key, out


def parse_random(spec: str, what: str = "--random") -> tuple[Random, int]:
    """``"key=U(a,b)xN"`` (uniform on [a, b)), ``"key=N(mean,std)xN"`` or, for a key of three
    numbers, ``"key=Ball(r)xN"`` (uniform in the ball of radius r) -> (Random, N)."""
    name, eq, rest = spec.partition("=")
    what = f"{what} {spec}"
    ball = _BALL.match(rest.strip()) if eq else None
    if ball is not None:
        return _parse_ball(_key(name, what), ball, what)
    m = _RANDOM.match(rest.strip()) if eq else None
    if m is None:
        raise SweepSpecError(f"{what}: expected KEY=U(a,b)xN, KEY=N(mean,std)xN or KEY=Ball(r)xN "
                             "(e.g. theta_scale=U(0,1.2)x100)")
    key = _key(name, what)
    if _BY_KEY[key].kind != "float":
        raise SweepSpecError(f"{what}: {key} is not a number, it cannot be drawn at random"
                             + (" with U or N (Ball(r) draws its three numbers)" if _three_numbers(key) else ""))
    try:
        a, b = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise SweepSpecError(f"{what}: the bounds must be numbers") from None
    n = int(m.group(4))
    if not (math.isfinite(a) and math.isfinite(b)):
        raise SweepSpecError(f"{what}: the bounds must be finite")
    if m.group(1) == "U" and not a < b:
        raise SweepSpecError(f"{what}: U(a,b) needs a < b")
    if m.group(1) == "N" and not b > 0:
        raise SweepSpecError(f"{what}: N(mean,std) needs std > 0")
    if n < 1:
        raise SweepSpecError(f"{what}: the number of draws must be >= 1")
    r = Random(key, m.group(1), a, b)
    if r.dist == "U":  # both ends must be valid values of the key (payload >= 0...)
        _convert(key, a, what)
        _convert(key, b - (b - a) * 1e-12, what)
    return r, n


def _three_numbers(key: str) -> bool:
    """``key`` takes exactly three numbers (``plant.payload_com``): what ``Ball(r)`` draws."""
    return _BY_KEY[key].kind == "floats" and _BY_KEY[key].length == 3


def _parse_ball(key: str, m: re.Match, what: str) -> tuple[Random, int]:
    if not _three_numbers(key):
        raise SweepSpecError(f"{what}: Ball(r) draws three numbers; {key} is not a key of three numbers")
    try:
        r = float(m.group(1))
    except ValueError:
        raise SweepSpecError(f"{what}: the radius must be a number") from None
    if not (math.isfinite(r) and r > 0):
        raise SweepSpecError(f"{what}: Ball(r) needs a finite radius r > 0")
    n = int(m.group(2))
    if n < 1:
        raise SweepSpecError(f"{what}: the number of draws must be >= 1")
    return Random(key, "Ball", r, 0.0), n


def _cases(table, source: str) -> tuple:
    """``[sweep.cases]``: ``name = {"file.key" = value, ...}`` (an empty table: the base file) ->
    ((name, {file key: value}), ...), each value checked as a file value."""
    if not isinstance(table, dict) or not table:
        raise SweepSpecError(f"{source} cases: must be a table of named cases, e.g. "
                             "cases.frozen = {\"controller.adapt\" = false}")
    out = []
    for name, values in table.items():
        what = f"{source} cases.{name}"
        if not name.strip():
            raise SweepSpecError(f"{what}: a case needs a name")
        if not isinstance(values, dict):
            raise SweepSpecError(f"{what}: must be a table of file values, e.g. {{\"controller.adapt\" = false}}")
        vals = {}
        for k, v in _flat(values).items():
            key = _key(k, what)
            vals[key] = _convert(key, v, what)
        out.append((name, vals))
    return tuple(out)


def make_sweep(grids=(), randoms=(), seed: int | None = None, table: dict | None = None,
               source: str = "[sweep]") -> Sweep:
    """A Sweep from ``--grid`` / ``--random`` strings on top of a ``[sweep]`` table (the strings win
    for a key both give); ``seed`` (else the table's, else 0) seeds the random draws. The table's
    ``cases`` (named sets of file values) are swept as the first grid, ``case``."""
    table = dict(table or {})
    g: dict[str, tuple] = {}
    r: dict[str, tuple] = {}
    tseed = table.pop("seed", 0)
    cases = _cases(table.pop("cases"), source) if "cases" in table else ()
    for name, v in _flat(table.pop("grid", {}) or {}).items():
        what = f"{source} grid.{name}"
        if not isinstance(v, list):
            raise SweepSpecError(f"{what}: must be a list of values")
        key, vals = _grid_values(_key(name, what), v, what)
        g[key] = vals
    for name, v in _flat(table.pop("random", {}) or {}).items():
        what = f"{source} random.{name}"
        if not isinstance(v, str):
            raise SweepSpecError(f"{what}: must be a string such as \"U(0,1.2)x100\"")
        rr, n = parse_random(f"{name}={v}", what=f"{source} random")
        r[rr.key] = (rr, n)
    if table:
        raise SweepSpecError(f"{source}: unknown key {sorted(table)[0]!r} (a [sweep] table has seed, cases, grid, "
                             "random)")
    for s in grids:
        key, vals = parse_grid(s)
        g[key] = vals
    for s in randoms:
        rr, n = parse_random(s)
        r[rr.key] = (rr, n)
    both = set(g) & set(r)
    if both:
        raise SweepSpecError(f"{sorted(both)[0]}: swept both as a grid and at random")
    for name, vals in cases:
        clash = sorted(set(vals) & (set(g) | set(r)))
        if clash:
            raise SweepSpecError(f"{source} cases.{name}: {clash[0]} is also swept (a grid or a random key)")
    if cases:
        g = {"case": tuple(name for name, _ in cases)} | g
    ns = {n for _, n in r.values()}
    if len(ns) > 1:
        raise SweepSpecError(f"the random keys are drawn jointly: give them one number of draws (got {sorted(ns)})")
    seed = tseed if seed is None else seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepSpecError(f"--seed must be an integer >= 0, got {seed!r}")
    return Sweep(tuple(g.items()), tuple(rr for rr, _ in r.values()), ns.pop() if ns else 0, seed, cases)


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@dataclass(frozen=True)
class Point:
    """One point: its index, the swept values ({file key: value}), the resolved experiment
    (:func:`rac.experiments.files.to_document`, plain data) and its hash."""

    index: int
    values: dict
    doc: dict
    key: str


def points(base: ArmConfig, sweep: Sweep) -> list[Point]:
    """Every point of ``sweep`` around ``base``, validated (a bad value raises before any work)."""
    draws: list[dict] = [{}]
    if sweep.randoms:
        rng = np.random.default_rng(sweep.seed)
        draws = []
        for _ in range(sweep.n_random):
            d = {}
            for r in sweep.randoms:
                d[r.key] = r.draw(rng)
            draws.append(d)
    base_doc = to_document(base)
    out = []
    combos = itertools.product(*[[(k, v) for v in vals] for k, vals in sweep.grids])
    cases = dict(sweep.cases)
    for combo, draw in itertools.product(list(combos), draws):
        values = dict(combo) | draw
        overrides = {k: v for k, v in values.items() if k != "case"}
        if "case" in values:
            overrides |= cases[values["case"]]
        overrides = {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items()}  # file values
        try:
            cfg = from_dict(base_doc, source="sweep point", overrides=overrides).resolved()
        except RacError as exc:
            shown = ", ".join(f"{k}={v}" for k, v in values.items())
            raise SweepSpecError(f"the point {shown}: {exc}") from None
        out.append(Point(len(out), values, to_document(cfg), experiment_hash(cfg)))
    return out


# -- the task (runs in a worker) -----------------------------------------------------------------

_MODELS: dict = {}


def cached_model(robot: str, locked_joints: tuple) -> tuple:
    """:func:`rac.experiments.arm.load_model`, once per (robot, locked joints) in this process."""
    k = (robot, tuple(locked_joints))
    if k not in _MODELS:
        _MODELS[k] = load_model(robot, locked_joints)
    return _MODELS[k]


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}"[:500]


def run_point(doc: dict) -> dict:
    """Run one resolved experiment (a plain dict) and return its row; never raises.

    The row has ``status`` (:data:`STATUSES`), ``error`` (one line, "" when ok) and the
    :data:`METRICS`. The model comes from :func:`cached_model`.
    """
    t0 = time.perf_counter()
    row: dict = {m: math.nan for m in METRICS}
    row.update(status="error", error="")
    try:
        cfg = from_dict(doc, source="point")
        try:
            with warnings.catch_warnings():  # the row's backend columns say what a fallback warning would
                warnings.simplefilter("ignore", NativeFallbackWarning)
                ctrl, plant, q0, extras = build(cfg, models=cached_model)
        except RacError as exc:
            row.update(status="refused", error=_one_line(exc))
        else:
            row["controller_backend"] = str(getattr(ctrl, "backend", ""))
            row["plant_backend"] = str(getattr(plant, "backend", ""))
            run = execute(cfg, ctrl, plant, q0, extras)
            row.update(point_metrics(run))
            row["status"] = "diverged" if run.failure is not None else "ok"
            if run.failure is not None:
                row["error"] = _one_line(run.failure)
    except Exception as exc:  # a point that fails is a row, never a crash of the sweep
        row.update(status="error", error=_one_line(exc))
    row["point_time_s"] = time.perf_counter() - t0
    row["worker"] = _worker_name()
    return row


def point_metrics(run) -> dict:
    """The table's metrics of an :class:`~rac.experiments.arm.ArmRun` (NaN where it has none)."""
    m, res = run.metrics, run.result
    out: dict = {}
    if not m or res is None:
        return out
    out["e_rms"] = m["e_rms_last_5s"]
    out["e_max"] = m["e_max"]
    out["e_final"] = m["e_final"]
    out["tau_max"] = m["tau_max"]
    tau = np.asarray(res.tau, dtype=float)
    if len(res.t) > 1:
        rate = np.abs(np.diff(tau, axis=0)) / np.diff(res.t)[:, None]
        out["tau_rate_max"] = float(np.nanmax(rate))
    truth = m.get("theta_true")  # the plant's θ in the controller's parameterisation (None: not in it)
    if truth is not None:  # θ̂ is the first len(θ) columns (a law's filter states follow it)
        theta = np.asarray(truth, dtype=float)
        th = np.asarray(res.theta_hat)[:, :theta.size]
        out["theta_error_initial"] = float(np.linalg.norm(th[0] - theta))
        out["theta_error_final"] = float(np.linalg.norm(th[-1] - theta))
    if m.get("theta_rel_error_final") is not None:
        out["theta_rel_error_final"] = m["theta_rel_error_final"]
    lim = m["limits"]
    for name in ("position", "velocity", "effort"):
        block = lim[name].get("requested", lim[name]) if name == "effort" else lim[name]
        fr = [f for f in block["fraction"] if f is not None]
        out[f"{name}_excursion"] = float(max(fr)) if fr else 0.0
    out["joint_limit_violations"] = float(m["joint_limit_violations"])
    out["wall_time_s"] = m["wall_time_s"]
    if "diverged" in m:
        out["diverged_t"] = float(m["diverged"]["t"])
    return out


# -- the table ------------------------------------------------------------------------------------

def row_of(point: Point, result: dict, sweep_keys: list[str]) -> dict:
    """A table row: the point's key and index, its swept values (dotted-key columns), seed, result."""
    row = {"point": point.key, "index": point.index}
    for k in sweep_keys:
        v = point.values[k]
        row[k] = v if not isinstance(v, (tuple, list)) else ",".join(map(str, v))
    row["seed"] = point.doc["seed"]
    row["status"] = result.get("status", "error")
    row["error"] = result.get("error", "")
    for m in METRICS:
        v = result.get(m, math.nan)
        row[m] = math.nan if v is None else float(v)
    row["worker"] = result.get("worker", "")
    for k in BACKENDS:
        row[k] = result.get(k, "")
    return row


def write_table(rows: list[dict], out: Path) -> None:
    """``out/results.parquet`` and ``out/results.csv`` (each atomically), rows in point order."""
    import csv
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..io import atomic_write_text, atomic_writer

    rows = sorted(rows, key=lambda r: r["index"])
    if rows:
        table = pa.Table.from_pylist(rows)
    else:
        table = pa.table({c: pa.array([], pa.string()) for c in ("point", "status", "error")})
    with atomic_writer(out / "results.parquet", "wb") as f:
        pq.write_table(table, f)
    buf = io.StringIO()
    cols = table.column_names
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({c: (repr(v) if isinstance(v, float) else v) for c, v in r.items()})
    atomic_write_text(out / "results.csv", buf.getvalue())


def read_table(out: Path) -> list[dict]:
    """The rows of ``out/results.parquet`` ([] if there is none)."""
    p = Path(out) / "results.parquet"
    if not p.is_file():
        return []
    import pyarrow.parquet as pq

    from ..errors import ResultFileError

    try:
        return pq.read_table(p).to_pylist()
    except Exception as exc:
        raise ResultFileError(f"{p} is not a readable results table: {exc}") from None


# -- running ---------------------------------------------------------------------------------------

@dataclass
class SweepRun:
    """What :func:`run_sweep` did: the rows (this sweep's points), counts, times, the cluster used.

    ``extras``: ``startup_s`` (points, table, cluster start), ``compute_s`` (from the cluster up to
    the last row written), s.
    """

    rows: list[dict]
    skipped: int
    ran: int
    wall_s: float
    workers: int
    scheduler: str
    dashboard: str | None = None
    interrupted: bool = False
    extras: dict = field(default_factory=dict)


class _ProgressLine:
    def __init__(self, total: int, stream, enabled: bool):
        self.total, self.stream, self.enabled = total, stream, enabled
        self.t0 = time.monotonic()
        self.done = self.failed = 0
        self._last = -math.inf

    def update(self, status: str, force: bool = False) -> None:
        self.done += 1
        self.failed += status != "ok"
        self.draw(force)

    def draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled:
            return
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        step = max(1, self.total // 10)  # not a terminal: a line every 10 % of the points
        if tty and now - self._last < 0.2 and not force and self.done < self.total:
            return
        if not tty and self.done % step and self.done < self.total:
            return
        self._last = now
        rem = self.total - self.done
        el = now - self.t0
        eta = f"{el / self.done * rem:.0f} s" if self.done else "?"
        self.stream.write(f"{chr(13) if tty else ''}sweep: {self.done - self.failed} done, {self.failed} failed, "
                          f"{rem} remaining, ETA {eta}, {el:.0f} s elapsed" + (" " if tty else "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and getattr(self.stream, "isatty", lambda: False)():
            self.stream.write("\n")
            self.stream.flush()


def _client(scheduler: str | None, workers: int | None, n_points: int):
    """(client, cluster or None, n_workers) for a scheduler address or a new LocalCluster."""
    from distributed import Client, LocalCluster

    scheduler = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise SweepSpecError(f"--scheduler {scheduler}: cannot connect ({_one_line(exc)})") from None
        return client, None, len(client.scheduler_info().get("workers", {}))
    n = workers or max(1, min(os.cpu_count() or 1, n_points))
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # inherited by the worker processes (set before they start)
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=":0", silence_logs=50, env=env)
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return Client(cluster), cluster, n


def run_sweep(base: ArmConfig, sweep: Sweep, out: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, quiet: bool = True, stream=None, on_row=None,
              on_start=None) -> SweepRun:
    """Run the points of ``sweep`` not finished in ``out`` and write ``out/results.parquet`` / ``.csv``.

    Args:
        base: the experiment around which the sweep varies.
        out: the output directory (created); a table already there from the same sweep is resumed
            (its ok / diverged / refused points are kept, not run again).
        scheduler: a Dask scheduler address (``tcp://host:port``; default ``DASK_SCHEDULER_ADDRESS``,
            else a new LocalCluster).
        workers: LocalCluster size (default: the CPU count, at most the number of points);
            0 runs the points in this process, one after the other, without Dask.
        quiet: no progress line.   stream: where the progress line goes (stderr).
        on_row(row): called in this process for each finished point.
        on_start(info): called once the cluster is up (``{"scheduler", "dashboard", "workers"}``).

    Ctrl-C cancels the remaining points, writes the table of what finished, closes the cluster and
    re-raises (:attr:`SweepRun.interrupted` is never seen: the exception carries ``rac_note``).
    """
    from ..io import make_output_dir

    out = make_output_dir(out, "--out")
    pts = points(base, sweep)
    by_key = {p.key: p for p in pts}
    if len(by_key) != len(pts):
        raise SweepSpecError("two points of the sweep are the same experiment (a grid repeats a default?)")
    old = read_table(out)
    foreign = [r for r in old if r.get("point") not in by_key]
    if foreign:
        raise SweepSpecError(f"{out} holds results of another sweep ({len(foreign)} points not in this one): "
                             "give another --out")
    rows = {r["point"]: r for r in old if r.get("status") in FINISHED}
    todo = [p for p in pts if p.key not in rows]
    keys = sweep.keys
    stream = stream or sys.stderr
    t0 = time.perf_counter()
    progress = _ProgressLine(len(todo), stream, not quiet)
    info = {"scheduler": "in-process", "dashboard": None, "workers": 0}
    last_write = [-math.inf]

    def done(p: Point, result: dict) -> None:
        row = row_of(p, result, keys)
        rows[p.key] = row
        progress.update(row["status"])
        if on_row is not None:
            on_row(row)
        if time.perf_counter() - last_write[0] > 1.0:  # the table stays current (atomically)
            write_table(list(rows.values()), out)
            last_write[0] = time.perf_counter()

    client = cluster = None
    futures = []
    t_up = time.perf_counter()
    try:
        if todo and workers == 0:
            if on_start is not None:
                on_start(info)
            for p in todo:
                done(p, run_point(p.doc))
        elif todo:
            from distributed import as_completed

            client, cluster, n = _client(scheduler, workers, len(todo))
            info = {"scheduler": client.scheduler.address, "dashboard": _dashboard(client), "workers": n}
            if on_start is not None:
                on_start(info)
            t_up = time.perf_counter()
            futures = [client.submit(run_point, p.doc, key=f"rac-point-{p.key}", pure=False)
                       for p in todo]
            owner = {f.key: by_key[f.key.removeprefix("rac-point-")] for f in futures}
            for f in as_completed(futures):
                try:
                    result = f.result()
                except Exception as exc:  # a lost worker (KilledWorker), a cancelled task...
                    result = {"status": "error", "error": _one_line(exc)}
                done(owner[f.key], result)
                f.release()
    except KeyboardInterrupt as exc:
        exc.rac_note = (f"stopped: {out / 'results.parquet'} has the {len(rows)} of {len(pts)} points that finished; "
                        "rerun the same command to finish the rest")
        raise
    finally:
        for f in futures:
            if not f.done():
                f.cancel()
        if rows or old:  # nothing ran and nothing was there (a scheduler that did not answer): no table
            write_table(list(rows.values()), out)
        progress.close()
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    ordered = [rows[p.key] for p in pts]
    return SweepRun(ordered, len(pts) - len(todo), len(todo), time.perf_counter() - t0, info["workers"],
                    info["scheduler"], info["dashboard"],
                    extras={"compute_s": time.perf_counter() - t_up, "startup_s": t_up - t0})


def _dashboard(client) -> str | None:
    try:
        return client.dashboard_link if "dashboard" in client.scheduler_info().get("services", {}) else None
    except Exception:
        return None
