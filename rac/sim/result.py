"""The sampled record of a closed-loop run, and its ``.npz`` file format.

Format ``rac.SimulationResult/2``: one ``.npz`` (no pickle) with the arrays ``t``,
``q``, ``qd``, ``tau``, ``theta_hat``, ``x``, ``x_d``, ``e``, one array
``signal.<name>`` per named controller signal (for the adaptive law ``v``, ``a``,
``rho``, ``w``, ``sigma`` and Theorem 1's ``V``; for a pose task ``R_d``, the desired
rotation (N, 3, 3), as x_d holds only the desired position), optionally ``theta_true``, and a
JSON string ``meta``. Files without ``R_d`` (pose runs saved before it was recorded) load
with :attr:`SimulationResult.R_d` None. Files of format 1 (arrays ``v``, ``w``, ``V`` at top level)
still load.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ResultFileError
from ..io import atomic_writer

FORMAT = "rac.SimulationResult/2"
#: the signal name of a pose run's desired rotation (N, 3, 3) (:meth:`rac.controllers.Controller.desired_rotation`)
DESIRED_ROTATION = "R_d"
_OLD_FORMATS = ("rac.SimulationResult/1",)


@dataclass
class SimulationResult:
    """Sampled closed-loop run. Arrays have the sample index first.

    Attributes:
        t: (N,) s.   q, qd: (N, n).   tau: (N, n) the torque the controller returned.
        theta_hat: (N, p) the estimate used for ``tau`` at that sample.
        x: (N, k) task position (k = m, or 3 for a pose task).   x_d: (N, k).
        e: (N, m) task error. A controller without a task (its outputs carry no x, x_d, e)
            gives empty (N, 0) arrays for the three.
        signals: named signals the controller returned at each sample, (N, ...) each;
            ``V`` is Theorem 1's Lyapunov function when the plant's θ was known; ``R_d``
            (N, 3, 3) the desired rotation of a pose task (:attr:`R_d`).
        theta_true: (p,) the plant's parameters in the controller's parameterisation, or None.
        joint_limit_violations: number of times a joint left its [lower, upper] range.
        joint_limit_samples: number of samples with some joint outside its range.
        joint_names: joint names, model order.
        info: settings and facts of the run (integrator, steps, wall time, ``complete``...);
            ``info["limits"]`` has the per-joint limit figures (:attr:`limits`).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    theta_hat: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    signals: dict = field(default_factory=dict)
    theta_true: np.ndarray | None = None
    joint_limit_violations: int = 0
    joint_limit_samples: int = 0
    joint_names: list = field(default_factory=list)
    info: dict = field(default_factory=dict)

    _ARRAYS = ("t", "q", "qd", "tau", "theta_hat", "x", "x_d", "e")

    def signal(self, name: str) -> np.ndarray:
        """The recorded signal ``name`` (N, ...), or NaNs of shape (N,) if it was not recorded."""
        if name in self.signals:
            return self.signals[name]
        return np.full(len(self.t), np.nan)

    @property
    def R_d(self) -> np.ndarray | None:
        """Desired end-effector rotation (N, 3, 3) of a pose run (the desired pose is (x_d, R_d)), or None."""
        return self.signals.get(DESIRED_ROTATION)

    @property
    def limits(self) -> dict:
        """Per-joint position, velocity and effort limit figures (see :func:`rac.sim.limits.limit_report`):
        the one limit report."""
        return self.info.get("limits", {})

    # the adaptive law's signals, by their old attribute names
    @property
    def v(self) -> np.ndarray:
        """Reference velocity v (N, n) (eq. (28))."""
        return self.signal("v")

    @property
    def w(self) -> np.ndarray:
        """Weighting w_t (N,)."""
        return self.signal("w")

    @property
    def V(self) -> np.ndarray:
        """Theorem 1's V (N,) (NaN where unknown)."""
        return self.signal("V")

    def save(self, path: str | Path) -> Path:
        """Write a ``.npz`` file (arrays + JSON metadata) atomically (temporary file, then rename); returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": FORMAT,
            "joint_limit_violations": self.joint_limit_violations,
            "joint_limit_samples": self.joint_limit_samples,
            "joint_names": list(self.joint_names),
            "signals": sorted(self.signals),
            "info": self.info,
        }
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        arrays.update({f"signal.{k}": np.asarray(v) for k, v in self.signals.items()})
        if self.theta_true is not None:
            arrays["theta_true"] = self.theta_true
        with atomic_writer(path) as f:
            np.savez_compressed(f, meta=np.array(json.dumps(meta, default=float)), **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "SimulationResult":
        """Read a file written by :meth:`save` (format 2, or the older format 1).

        Nothing is unpickled.

        Raises:
            FileNotFoundError: no such file (a :class:`~rac.errors.RacError` too).
            ResultFileError: the file is truncated, corrupt, or not a rac result (named in the message).
        """
        from ..errors import RacError

        if not isinstance(path, (str, Path)):
            raise ResultFileError(f"path must be a file name (str or Path), got {path!r}")
        path = Path(path)
        if not path.is_file():
            raise _ResultFileNotFound(f"no result file {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                if not hasattr(z, "files"):
                    raise ResultFileError(f"{path} is not a rac result file (a single .npy array, not an .npz archive)")
                if "meta" not in z:
                    raise ResultFileError(f"{path} is not a rac result file (no metadata)")
                meta = json.loads(str(z["meta"]))
                if not isinstance(meta, dict):
                    raise ResultFileError(f"{path} is not a rac result file (its metadata is not an object)")
                fmt = meta.get("format")
                if fmt == FORMAT:
                    signals = {k: z[f"signal.{k}"] for k in meta["signals"]}
                elif fmt in _OLD_FORMATS:
                    signals = {k: z[k] for k in ("v", "w", "V")}
                else:
                    raise ResultFileError(f"{path}: unknown result format {fmt!r} (this rac reads {FORMAT})")
                kw = {k: z[k] for k in cls._ARRAYS}
                theta_true = z["theta_true"] if "theta_true" in z else None
            res = cls(**kw, signals=signals, theta_true=theta_true,
                      joint_limit_violations=int(meta["joint_limit_violations"]),
                      joint_limit_samples=int(meta["joint_limit_samples"]), joint_names=list(meta["joint_names"]),
                      info=dict(meta["info"]))
        except RacError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, KeyError, TypeError, ValueError, UnicodeDecodeError,
                zipfile.LargeZipFile, NotImplementedError) as exc:
            why = ("it is not an .npz archive of arrays (rac never loads pickled data)" if "pickle" in str(exc).lower()
                   else f"{type(exc).__name__}: {exc}")
            raise ResultFileError(f"{path} is not a readable rac result file (truncated, corrupt or of another "
                                  f"program): {why}") from None
        N = len(res.t)
        if any(np.shape(getattr(res, k))[:1] != (N,) for k in cls._ARRAYS):
            raise ResultFileError(f"{path}: the arrays of the result have inconsistent lengths")
        return res

    def __len__(self) -> int:
        return len(self.t)


class _ResultFileNotFound(ResultFileError, FileNotFoundError):
    """No such result file."""
