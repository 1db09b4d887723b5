"""The ``rac`` command line: ``rac info | reproduce | simulate | view | bench``.

Each command lives in its own module (listed in :mod:`rac.cli.commands`) with ``add_parser(sub)``
(its options) and ``run(args) -> exit status``, imported only when it runs; this module builds
the parser (the chosen command's in full, the others as one help line each) and
turns every user error into one line ``rac: error: ...`` on stderr (no traceback
unless ``--debug``) and an exit status:

====  =====================================================================
0     success
1     an unexpected internal error, or the system refused (disk full...)
2     a usage error: a bad option, a bad input file or value, an unwritable output
3     the run diverged or its integrator stalled (partial results are kept)
130   interrupted (Ctrl-C); partial results are kept, marked incomplete
143   terminated by SIGTERM (129: SIGHUP); partial results kept as for Ctrl-C
====  =====================================================================

SIGTERM and SIGHUP (``kill``, ``timeout``, a closed terminal, a test runner stopping) end rac the
way Ctrl-C does: :class:`Terminated` is a ``KeyboardInterrupt``, so every command's
partial-results path runs (files marked ``"complete": false``) and the children it started are
stopped by their context managers.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import traceback
import warnings

from ..errors import RacError, SimulationDivergedError, with_advice
from .commands import COMMANDS, module

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


class Terminated(KeyboardInterrupt):
    """rac received SIGTERM or SIGHUP (``signum``); handled as Ctrl-C, exit status 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _terminated(signum, frame):
    raise Terminated(signum)


def _catch_termination() -> dict:
    """Install the SIGTERM/SIGHUP handlers (main thread only); returns the previous ones."""
    previous = {}
    if threading.current_thread() is not threading.main_thread():
        return previous
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None:
            previous[sig] = signal.signal(sig, _terminated)
    return previous


def _run_command(args) -> int:
    """``args.func(args)`` with SIGTERM/SIGHUP raising :class:`Terminated`; the previous handlers after."""
    previous = _catch_termination()
    try:
        return args.func(args)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class UsageError(Exception):
    """A command-line usage error (raised by the parser instead of exiting)."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (raised, so :func:`main` reports them)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _command(argv) -> str | None:
    """The command ``argv`` names (its first word that is not an option), or None."""
    names = {name for name, _ in COMMANDS}
    for word in argv:
        if not word.startswith("-"):
            return word if word in names else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser: ``command``'s options in full (its module imported), every other command as its
    one-line help (None: all of them in full, as documentation tools want)."""
    ap = _Parser(prog="rac", description="Adaptive control of kinematically redundant robots "
                 "(Luo, Ahmad & Zribi 1992) on Pinocchio models.",
                 epilog="exit status: 0 success, 1 internal or system error, 2 usage error, "
                        "3 diverged or stalled run, 130 interrupted")
    _common(ap, argparse.SUPPRESS)
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    for name, help_ in COMMANDS:
        if command is None or name == command:
            module(name).add_parser(sub)
        else:
            sub.add_parser(name, help=help_)
    for p in sub.choices.values():
        _common(p, argparse.SUPPRESS)
    ap.set_defaults(debug=False, quiet=False)
    return ap


def _common(p: argparse.ArgumentParser, default) -> None:
    p.add_argument("--debug", action="store_true", default=default, help="show the traceback of an error")
    p.add_argument("--quiet", action="store_true", default=default, help="no progress display")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


#: attribute a command sets on an exception to append where its partial results are
NOTE = "rac_note"


def _note(exc: BaseException) -> str:
    note = getattr(exc, NOTE, None)
    return f"; {' '.join(str(note).split())}" if note else ""


def _options(parser: argparse.ArgumentParser, cmd: str) -> set:
    """The dests of command ``cmd``'s options."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and cmd in action.choices:
            return {a.dest for a in action.choices[cmd]._actions}
    return set()


def _advised(exc: RacError, parser, args) -> str:
    """The error's one line, with its advice in this command's words (advice about options the
    command lacks is dropped: ``rac simulate`` has no ``--method``)."""
    if not exc.advice:
        return _one_line(exc)
    return _one_line(with_advice(exc.plain, exc.advice, _options(parser, getattr(args, "cmd", ""))))


def main(argv=None) -> int:
    """Run ``rac`` with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    debug = "--debug" in argv
    parser = build_parser(_command(argv) or "")
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"rac: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    args.argv = argv
    # numpy's floating-point warnings would print lines before rac's own one-line error: rac checks
    # every quantity for NaN/inf itself and names it (NonFiniteError, SimulationDivergedError)
    warnings.filterwarnings("ignore", message=r"(overflow|invalid value|divide by zero) encountered",
                            category=RuntimeWarning)
    try:
        return _run_command(args)
    except BrokenPipeError:  # `rac ... | head`: the reader left; stop quietly (as Python's docs advise)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_FAILURE
    except KeyboardInterrupt as exc:
        if debug:
            traceback.print_exc()
        if isinstance(exc, Terminated):
            print(f"rac: terminated ({exc}){_note(exc)}", file=sys.stderr)
            return 128 + exc.signum
        print("rac: interrupted" + _note(exc), file=sys.stderr)
        return EXIT_INTERRUPTED
    except SimulationDivergedError as exc:
        error, status, message = exc, EXIT_DIVERGED, "rac: error: " + _advised(exc, parser, args)
    except RacError as exc:
        error, status, message = exc, EXIT_USAGE, "rac: error: " + _advised(exc, parser, args)
    except OSError as exc:
        error, status, message = exc, EXIT_FAILURE, "rac: error: " + _one_line(exc)
    except Exception as exc:  # a bug: say so in one line, the traceback with --debug
        error, status = exc, EXIT_FAILURE
        message = (f"rac: internal error (please report it; --debug shows the traceback): "
                   f"{type(exc).__name__}: {_one_line(exc)}")
    if debug:
        traceback.print_exception(type(error), error, error.__traceback__)
    print(message + _note(error), file=sys.stderr)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
