"""The ``rac run`` command: one experiment file (:mod:`rac.experiments.files`), run as ``rac simulate`` runs."""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("run", help="run an experiment file (TOML): what rac simulate writes, plus the resolved "
                       "experiment.toml that reruns it exactly",
                       description="Run the experiment a TOML file describes (docs/experiment-files.md). "
                       "With --out, writes run.npz, metrics.json and experiment.toml (every default filled in; "
                       "`rac run DIR/experiment.toml` reruns it).")
    p.add_argument("experiment", help="experiment file (.toml), e.g. examples/panda_mujoco.toml")
    p.add_argument("--out", help="output directory: run.npz, metrics.json, experiment.toml")
    p.set_defaults(func=run)


def run(a) -> int:
    from ..experiments.arm import ExperimentConfigError
    from ..experiments.files import ExperimentFileError, load, resolved_text
    from ..io import atomic_write_text, check_output_dir, make_output_dir
    from .simulate import run_config

    cfg = load(a.experiment)
    out = check_output_dir(a.out, "--out") if a.out else None  # before any work
    try:
        cfg = cfg.resolved()
    except ExperimentConfigError as exc:
        raise ExperimentFileError(f"{a.experiment}: {exc}") from None
    text = resolved_text(cfg, header=f"rac run {a.experiment}: the resolved experiment (every default filled in)\n"
                         "rerun it exactly with: rac run experiment.toml")

    def write(out_dir):
        if out_dir is not None:
            atomic_write_text(make_output_dir(out_dir, "--out") / "experiment.toml", text)

    return run_config(a, cfg, out, names={"q0": "robot.q0"}, before_run=write)
