"""The ``rac`` commands: one module per command, imported only when that command runs.

**Adding a command** takes two steps:

1. a module ``rac/cli/<name>.py`` with ``add_parser(sub)`` (``p = sub.add_parser("<name>",
   help=HELP)``, its options, ``p.set_defaults(func=run)``) and ``run(args) -> exit status``
   (errors as :class:`~rac.errors.RacError`: one line, exit 2). Keep the module's top-level
   imports light (argparse, ``._args``): the heavy ones (rac.experiments, rac.sim, mujoco,
   meshcat, matplotlib) go inside ``run()`` or ``add_parser()``, which only that command pays;
2. one line in :data:`COMMANDS` below: ``("<name>", "<the same one-line help>")``.

``rac --help`` lists :data:`COMMANDS` with their one-line help without importing any command
module (``tests/test_cli_lazy.py`` checks that, and that each line's help is the one its
module registers); ``rac <name> ...`` imports ``rac.cli.<name>`` alone and builds its parser.
"""

from __future__ import annotations

import importlib

#: (name, one-line help) of every command, in the order ``rac --help`` lists them; the module is
#: ``rac.cli.<name>``
COMMANDS: tuple[tuple[str, str], ...] = (
    ("info", "load a robot and print its model summary and base parameters"),
    ("reproduce", "run the paper's section 6 (zero dynamics, baselines, our law): metrics.json, figures, report.md"),
    ("simulate", "the adaptive law on any arm: a path from its start, on a Pinocchio or MuJoCo plant, continuous "
                 "or sampled"),
    ("run", "run an experiment file (TOML): what rac simulate writes, plus the resolved experiment.toml that reruns "
            "it exactly"),
    ("sweep", "run an experiment file over grids and random draws on Dask (a local cluster by default, or "
              "--scheduler)"),
    ("view", "replay a saved run (.npz) or a self-motion in meshcat (live or as HTML)"),
    ("bench", "time step/evaluate against rnea (Python and native), the sampled loop end to end, the paper run"),
)

NAMES = tuple(name for name, _ in COMMANDS)


def module(name: str):
    """The module of command ``name`` (imported now)."""
    return importlib.import_module(f"{__package__}.{name}")
