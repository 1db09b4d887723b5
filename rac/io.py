"""Writing outputs safely: atomic files, output-path checks, and a run manifest.

* :func:`atomic_writer` / :func:`atomic_write_text`: a file is written to a temporary
  file in the same directory and renamed over the target only when complete, so a
  reader (or an interrupted run) never sees a half-written file.
* :func:`check_output_dir` / :func:`check_output_file`: validate an output path before
  any work starts (an existing file where a directory is needed, a missing or
  read-only parent), raising :class:`~rac.errors.OutputPathError` naming the path.
* :class:`RunManifest`: ``run.json`` in an output directory lists the files of the
  run that wrote it, whether the run completed and why not; the files a previous run
  listed (and recognisable rac files of known names) are removed when a new run
  starts, so old and new results never mix.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator, Sequence

from .errors import OutputPathError, ResultFileError

MANIFEST = "run.json"
MANIFEST_FORMAT = "rac.run/1"


@contextlib.contextmanager
def atomic_writer(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success it replaces ``path`` atomically.

    On any exception (including KeyboardInterrupt) the temporary file is removed and
    ``path`` is left as it was. The file gets the permissions an ``open()`` would give it
    (those of the file it replaces, else 0o666 less the umask), not mkstemp's private 0o600.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _file_mode(path))
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _file_mode(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_writer(path, "w") as f:
        f.write(text)
    return Path(path)


def _existing_ancestor(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _writable_dir(d: Path, what: str, name: str, target: Path) -> None:
    if not d.is_dir():
        raise OutputPathError(f"{name} = {str(target)!r}: {what} {str(d)!r} is a file, not a directory")
    if not os.access(d, os.W_OK | os.X_OK):
        raise OutputPathError(f"{name} = {str(target)!r}: no permission to write in {str(d)!r}")
    try:  # a real probe: access() says yes to root on a read-only or virtual file system
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as exc:
        raise OutputPathError(f"{name} = {str(target)!r}: cannot write in {str(d)!r} ({exc.strerror})") from None


def check_output_dir(path: str | Path, name: str = "out") -> Path:
    """``path`` as a Path if it is, or can be created as, a writable directory; else OutputPathError.

    Nothing is created.
    """
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{name} must be a directory, got {str(p)!r}, which is an existing file")
    _writable_dir(_existing_ancestor(p), "the existing path" if not p.exists() else "the directory", name, p)
    return p


def make_output_dir(path: str | Path, name: str = "out") -> Path:
    """Check ``path`` as :func:`check_output_dir` does, then create it; OutputPathError if that fails."""
    p = check_output_dir(path, name)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{name} = {str(p)!r}: cannot create the directory ({exc.strerror})") from None
    return p


def check_output_file(path: str | Path, name: str = "out", suffix: str | None = None) -> Path:
    """``path`` (with ``suffix`` added if it has another) if a file can be written there; else OutputPathError.

    Nothing is created.
    """
    p = Path(path).expanduser()
    if suffix is not None and p.suffix != suffix and not p.is_dir():
        p = p.with_suffix(suffix)
    if p.is_dir():
        raise OutputPathError(f"{name} must be a file name, got {str(p)!r}, which is a directory")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{name} = {str(p)!r}: the file exists and is not writable")
    _writable_dir(_existing_ancestor(p.parent), "the path", name, p)
    return p


class RunManifest:
    """``run.json`` of an output directory: what this run wrote, and whether it finished.

    Args:
        directory: the output directory (created by :meth:`start`).
        command: what ran (recorded as is, e.g. the command line).
        known_outputs: file names the run may write. :meth:`start` removes the files an
            earlier manifest lists, and any of these names that is a rac file (a JSON or
            ``.npz`` whose ``format`` starts with ``rac.``); a file of the same name that is
            not rac's is left alone (the new run replaces it only when it writes its own).

    The manifest is written (atomically) at :meth:`start` with ``"complete": false`` and
    again at :meth:`finish`, which lists every file under the directory written since
    :meth:`start` (and those given to :meth:`add`), as paths relative to it.
    """

    def __init__(self, directory: str | Path, command: str, known_outputs: Sequence[str] = ()):
        self.dir = Path(directory)
        self.command = command
        self.known = list(known_outputs)
        self.files: list[str] = []
        self.data: dict = {}
        self.t0 = 0.0

    def _inside(self, name: str) -> Path | None:
        p = Path(name)
        if p.is_absolute() or ".." in p.parts or name in ("", MANIFEST):
            return None
        return self.dir / p

    def start(self) -> list[str]:
        """Create the directory, remove the previous run's files; returns the names removed."""
        self.dir.mkdir(parents=True, exist_ok=True)
        listed: set[str] = set()
        prev = self.dir / MANIFEST
        if prev.is_file():
            try:
                listed.update(str(f) for f in json.loads(prev.read_text()).get("files", []))
            except (ValueError, OSError, AttributeError, TypeError):
                pass  # an unreadable manifest: remove recognisable rac files only
        removed = []
        for name in sorted(listed | set(self.known)):
            f = self._inside(name)
            if f is None or not f.is_file():  # only files inside the directory
                continue
            if name in listed or is_rac_file(f):
                f.unlink()
                removed.append(name)
        self.data = {"format": MANIFEST_FORMAT, "command": self.command,
                     "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                     "complete": False, "reason": "running (or stopped without a trace)", "files": []}
        self._write()
        # the file system's clock (coarser than time.time()) dates the start
        self.t0 = (self.dir / MANIFEST).stat().st_mtime
        return removed

    def add(self, path: str | Path) -> None:
        """Record a file (under the directory) as written by this run."""
        p = Path(path)
        name = str(p.relative_to(self.dir)) if p.is_absolute() or p.parts[:len(self.dir.parts)] == self.dir.parts \
            else str(p)
        if name not in self.files:
            self.files.append(name)

    def written(self) -> list[str]:
        """Files under the directory modified since :meth:`start` (relative paths), and those added."""
        found = set(self.files)
        for f in self.dir.rglob("*"):
            if f.is_file() and f.name != MANIFEST and not f.name.endswith(".tmp"):
                try:
                    if f.stat().st_mtime >= self.t0:
                        found.add(str(f.relative_to(self.dir)))
                except OSError:
                    pass
        return sorted(found)

    def finish(self, complete: bool, reason: str | None = None) -> None:
        """Record the outcome: ``complete``, why not, and the files this run wrote."""
        self.data.update(complete=bool(complete), reason=reason, files=self.written(),
                         finished=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"))
        if complete:
            self.data.pop("reason", None)
        self._write()

    def _write(self) -> None:
        atomic_write_text(self.dir / MANIFEST, json.dumps(self.data, indent=2) + "\n")


def is_rac_file(path: Path) -> bool:
    """True if ``path`` is a JSON or ``.npz`` file written by rac (its ``format`` starts with ``rac.``)."""
    try:
        if path.suffix == ".json":
            fmt = json.loads(path.read_text()).get("format", "")
        elif path.suffix == ".npz":
            import numpy as np

            with np.load(path, allow_pickle=False) as z:
                fmt = json.loads(str(z["meta"])).get("format", "")
        else:
            return False
    except Exception:  # unreadable or foreign: not recognisably rac's
        return False
    return isinstance(fmt, str) and fmt.startswith("rac.")


def read_json(path: str | Path, what: str = "JSON file") -> dict:
    """A JSON object from ``path``, or ResultFileError naming the file."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultFileError(f"{p} is not a readable {what}: {exc}") from None
    if not isinstance(data, dict):
        raise ResultFileError(f"{p} is not a {what} (top level is {type(data).__name__})")
    return data
