"""The ``rac`` command line: ``rac info | reproduce | simulate | bench``.

Each command lives in its own module of :mod:`rac.cli_cmds` with ``add_parser(sub)``
(its options) and ``run(args) -> exit status``; this module builds the parser and
turns rac's errors into one line on stderr.
"""

from __future__ import annotations

import argparse
import sys

from .cli_cmds import COMMANDS
from .errors import RacError


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="rac", description="Adaptive control of kinematically redundant robots "
                                 "(Luo, Ahmad & Zribi 1992) on Pinocchio models.")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for cmd in COMMANDS:
        cmd.add_parser(sub)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except RacError as exc:
        print(f"rac: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
