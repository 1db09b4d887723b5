"""The ``rac sweep`` command: an experiment file over grids and random draws, on Dask distributed."""

from __future__ import annotations

_EPILOG = ("Points: the cartesian product of the grids times the random draws (drawn jointly with --seed). "
           "Keys are the experiment file's (controller.K_r_scale) or a unique last part (payload, theta_scale). "
           "Results: DIR/results.parquet, results.csv, summary.md, plots; a rerun skips the finished points. "
           "Needs the sweep extra: pip install 'rac[sweep]'.")


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run an experiment file over grids and random draws on Dask (a local "
                       "cluster by default, or --scheduler)", description=_EPILOG)
    p.add_argument("experiment", help="experiment file (.toml); its [sweep] table, if any, is the default sweep")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="a grid axis, e.g. controller.K_r_scale=50,100,200 (repeatable)")
    p.add_argument("--random", action="append", default=[], metavar="KEY=U(a,b)xN",
                   help="N random draws, uniform U(a,b) or normal N(mean,std), e.g. theta_scale=U(0,1.2)x100")
    p.add_argument("--seed", type=int, help="seed of the random draws (default: [sweep] seed, else 0)")
    p.add_argument("--out", required=True, help="output directory (an existing sweep there is resumed)")
    p.add_argument("--scheduler", help="a Dask scheduler address, tcp://HOST:PORT (default: "
                   "$DASK_SCHEDULER_ADDRESS, else a local cluster)")
    p.add_argument("--workers", type=int, help="local cluster workers (default: the CPU count); 0: run in this "
                   "process without Dask")
    p.set_defaults(func=run)


def run(a) -> int:
    import sys
    from pathlib import Path

    from ..errors import ArgumentError
    from ..experiments.files import ExperimentFileError, load, resolved_text, tomllib

    base = load(a.experiment)  # the file's errors first, with their lines
    table = tomllib.loads(Path(a.experiment).read_text()).get("sweep", {})
    try:
        import distributed  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError as exc:
        raise ArgumentError(f"rac sweep needs the sweep extra ({exc.name} is missing): pip install 'rac[sweep]'") \
            from None
    from ..experiments.sweep import SweepSpecError, make_sweep, run_sweep
    from ..experiments.sweep_report import write_report
    from ..io import atomic_write_text, check_output_dir

    if a.workers is not None and a.workers < 0:
        raise SweepSpecError(f"--workers must be >= 0, got {a.workers}")
    if a.scheduler and a.workers:
        raise SweepSpecError("--workers sizes a local cluster; with --scheduler the cluster is the scheduler's")
    if not isinstance(table, dict):
        raise ExperimentFileError(f"{a.experiment}: sweep must be a table ([sweep])")
    sweep = make_sweep(a.grid, a.random, a.seed, table=table, source=f"{a.experiment} [sweep]")
    if not sweep.grids and not sweep.randoms:
        raise SweepSpecError("nothing to sweep: give --grid or --random (or a [sweep] table in the file)")
    out = check_output_dir(a.out, "--out")
    try:
        base_resolved = base.resolved()
    except ExperimentFileError:
        raise
    except Exception as exc:
        raise ExperimentFileError(f"{a.experiment}: {exc}") from None
    quiet = getattr(a, "quiet", False)

    def started(info):
        if not quiet:
            where = info["scheduler"]
            dash = f"; dashboard {info['dashboard']}" if info.get("dashboard") else ""
            print(f"sweep: {sweep.size()} points on {where} ({info['workers']} workers){dash}", file=sys.stderr)

    run_ = run_sweep(base, sweep, out, scheduler=a.scheduler, workers=a.workers, quiet=quiet, on_start=started)
    atomic_write_text(out / "experiment.toml", resolved_text(base_resolved, header=f"rac sweep {a.experiment}: "
                                                             "the base experiment, resolved"))
    write_report(run_.rows, sweep, out, run_)
    counts = {s: sum(r["status"] == s for r in run_.rows) for s in ("ok", "diverged", "refused", "error")}
    print(f"{len(run_.rows)} points ({run_.skipped} finished before, {run_.ran} run in {run_.wall_s:.1f} s): "
          + ", ".join(f"{n} {s}" for s, n in counts.items()))
    print(f"wrote {out / 'results.parquet'}, results.csv, summary.md and plots")
    return 0
