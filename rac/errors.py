"""rac's exception types.

Every error rac raises on bad input is a subclass of :class:`RacError`, and of the
built-in exception a user would expect (``ValueError``, ``FileNotFoundError``...),
so ``except ValueError`` keeps working.
"""


from typing import NamedTuple


class Advice(NamedTuple):
    """A fix an error message suggests, in the words of the library and of the command line.

    ``rac``'s commands show only the advice whose option they have (``dest``): a hint about
    ``method='Radau'`` is dropped by a command without ``--method``.
    """

    dest: str  # the keyword argument / the CLI option's dest ("sigma_width", "method", "duration")
    api: str  # e.g. "set sigma_width > 0 (e.g. 0.01)"
    cli: str  # e.g. "set --sigma-width > 0 (e.g. 0.01)"


class RacError(Exception):
    """Base class of all rac errors.

    Attributes:
        advice: the :class:`Advice` its message ends with (empty by default).
        plain: the message without the advice (None: no advice).
    """

    advice: tuple = ()
    plain: str | None = None

    def advise(self, *advice: Advice) -> "RacError":
        """This error with ``advice`` appended to its message (as ``; api``); returns self."""
        if advice:
            self.plain = str(self) if self.plain is None else self.plain
            self.advice = tuple(self.advice) + tuple(advice)
            self.args = (self.plain + "".join(f"; {a.api}" for a in self.advice),) + self.args[1:]
        return self


def with_advice(message: str, advice, dests) -> str:
    """``message`` followed by the command-line form of the advice whose option is in ``dests``."""
    return message + "".join(f"; {a.cli}" for a in advice if a.dest in dests)


class RobotLoadError(RacError, ValueError):
    """A robot model could not be loaded (malformed URDF, unknown robot name...)."""


class RobotFileNotFoundError(RacError, FileNotFoundError):
    """The URDF file given does not exist."""


class UnknownRobotError(RobotLoadError):
    """The name is neither a file nor a robot of example-robot-data."""


class UnknownFrameError(RacError, KeyError):
    """A frame or joint name is not in the model."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""


class UnsupportedModelError(RacError, ValueError):
    """The model has joints rac does not handle (nq != nv: free-flyer, continuous...)."""


class NotRedundantError(RacError, ValueError):
    """The task dimension m is not below the number of joints n."""


class ShapeError(RacError, ValueError):
    """An array argument has the wrong shape."""


class SingularJacobianError(RacError, ArithmeticError):
    """J J^T is (numerically) singular, so J^+ = J^T (J J^T)^-1 does not exist."""


class GainError(RacError, ValueError):
    """A gain is not valid (not symmetric positive definite, wrong sign...)."""


class ArgumentError(RacError, ValueError):
    """An argument has a value that is not allowed (the message names it, the value and what is allowed)."""


class TrajectoryError(ArgumentError):
    """A desired path is ill-defined beyond a bad number (an orientation that is not a rotation,
    a slerp of a half turn, a missing rotation_duration); numbers and shapes raise
    ArgumentError / ShapeError as everywhere."""


class NonFiniteError(RacError, ArithmeticError):
    """A computation produced NaN or inf (the message names the quantity and its cause)."""


class ResultFileError(RacError, ValueError):
    """A file is not a readable rac result (corrupt, truncated, or of another program); names the file."""


class OutputPathError(RacError, OSError):
    """An output path cannot be written (an existing file where a directory is needed, no permission...)."""


class ResourceError(RacError, MemoryError):
    """A request would need more memory than the machine has (the message gives the estimate)."""


class SimulationDivergedError(RacError, ArithmeticError):
    """A simulation left the admissible region (non-finite state or a bound exceeded).

    Attributes:
        t: time (s) at which the divergence was detected.
        reason: what was wrong, in words.
        partial: the result up to the last good sample (a ``SimulationResult``) or None.
    """

    def __init__(self, t: float, reason: str, partial=None):
        super().__init__(f"simulation {self._verb} at t = {t:.6g} s: {reason}")
        self.t = t
        self.reason = reason
        self.partial = partial

    _verb = "diverged"


class IntegratorStalledError(SimulationDivergedError):
    """The integrator's step collapsed (stiff or discontinuous closed loop): the run would not finish.

    Same attributes as :class:`SimulationDivergedError`.
    """

    _verb = "stopped"


class RacWarning(UserWarning):
    """Base class of rac's warnings."""


class EffortLimitWarning(RacWarning, RuntimeWarning):
    """A controller commanded a torque beyond the model's effort limit (it is not clamped)."""


class LimitError(RacError, ValueError):
    """A torque, rate or joint limit given is not valid (not > 0, wrong shape)."""


class JointRangeError(RacError, ValueError):
    """A configuration given is outside the joint ranges (URDF position limits) where it must be inside."""


class PlantMismatchError(RacError, ValueError):
    """A simulator's compiled model does not have the dynamics of the Pinocchio model it was built from."""


class PlantOptionError(RacError, ValueError):
    """A plant option (armature, damping, friction, payload, integrator...) is not valid."""


class NativeUnavailableError(RacError, ImportError):
    """The native controller step was requested but the extension is not built."""


class NativeFallbackWarning(RacWarning):
    """The native step was requested, but part of the controller (a user callable) runs in Python."""


class ViewerError(RacError, RuntimeError):
    """The meshcat viewer could not start, or a scene could not be built or exported."""


class ViewerDisconnectedError(ViewerError):
    """The meshcat server stopped answering (closed, killed or too slow)."""


class ViewerUnavailableError(ViewerError, ImportError):
    """The optional viewer dependencies (meshcat) are not installed."""


class RunFileError(ResultFileError):
    """A saved run (.npz) is corrupt, not a rac result, or does not belong to the robot given."""


class RunFileNotFoundError(RunFileError, FileNotFoundError):
    """A saved run (.npz) does not exist."""


class RobotError(RacError, RuntimeError):
    """A real arm (or a server speaking its protocol) could not be driven: the base of rac.hw's errors.

    Attributes:
        t: the robot's time (s, from the loop start) at which it happened, or None before the loop.
        reason: what was wrong, in words.
        partial: the run recorded up to the stop (a ``SimulationResult``) or None.
    """

    def __init__(self, reason: str, t: float | None = None, partial=None):
        super().__init__(reason if t is None else f"{self._what} at t = {t:.4g} s: {reason}")
        self.t = t
        self.reason = reason
        self.partial = partial

    _what = "robot loop stopped"


class RobotUnavailableError(RobotError, ImportError):
    """The optional robot client library (pylibfranka, extra ``franka``) is not installed."""


class RobotConnectionError(RobotError, ConnectionError):
    """The robot (or simulation server) could not be reached or refused the connection."""


class RobotModelMismatchError(RobotError, ValueError):
    """rac's robot model does not match the robot's own (joint order, flange frame, gravity)."""


class ConfirmationRequiredError(RacError, ValueError):
    """A command that moves a real arm was started without its explicit confirmation (``--confirm``)."""


class WatchdogError(RobotError):
    """rac's watchdog stopped the torque loop (zero torque sent, motion finished): the base of its reasons."""

    _what = "watchdog stopped the robot"


class LoopOverrunError(WatchdogError):
    """A loop iteration, or the robot's period between two states, took longer than the overrun threshold."""


class CommandLimitError(WatchdogError):
    """A joint position, velocity or commanded torque left the URDF's limits (the command is never clamped)."""


class NonFiniteCommandError(WatchdogError):
    """The measured state or the torque command was NaN or inf."""


class ControllerFailedError(WatchdogError):
    """The controller raised inside the torque loop (its exception is the ``__cause__``)."""


class RobotReflexError(RobotError):
    """The robot aborted the motion itself (libfranka's ControlException); ``errors`` names its reflexes.

    Attributes:
        errors: the robot's error flags that were set (e.g. ``["communication_constraints_violation"]``).
    """

    _what = "the robot aborted the motion"

    def __init__(self, reason: str, t: float | None = None, partial=None, errors=()):
        super().__init__(reason, t, partial)
        self.errors = list(errors)


class MeasurementFaultError(RacError, ValueError):
    """A sampled loop's measurement is faulty and the :class:`rac.FaultPolicy` says to stop (:mod:`rac.sim.faults`)."""


class NonFiniteMeasurementError(MeasurementFaultError):
    """q or q̇ measured NaN or inf."""


class MeasurementJumpError(MeasurementFaultError):
    """q moved farther than the policy's ``max_jump`` from its prediction q_prev + T q̇_prev."""


class StaleMeasurementError(MeasurementFaultError):
    """A sample repeats the previous one (q and q̇ identical while q̇ ≠ 0, or its time stamp does not advance)."""


class LateMeasurementError(MeasurementFaultError):
    """A sample came more than (1 + late_tolerance) dt after the previous one."""
