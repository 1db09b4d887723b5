"""Reading a saved run (.npz) for the viewer, with errors that name the file."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

from ..errors import RacError, ResultFileError, RunFileError, RunFileNotFoundError
from ..robot import Robot, load_robot
from ..robot.registry import RUN_FILE_ROBOTS
from ..sim.result import SimulationResult


def load_run(path: str | Path) -> SimulationResult:
    """:meth:`SimulationResult.load` with one clear error per failure.

    Raises:
        RunFileNotFoundError: no such file.
        RunFileError: not a readable rac result (not an .npz, truncated, no metadata,
            unknown format, inconsistent arrays).
    """
    path = Path(path)
    if not path.is_file():
        raise RunFileNotFoundError(f"run file {path} not found")
    try:
        res = SimulationResult.load(path)
    except ResultFileError as exc:  # names the file and says what is wrong
        raise RunFileError(str(exc)) from exc
    except (ValueError, KeyError, OSError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise RunFileError(f"{path} is not a readable rac run file ({type(exc).__name__}: {exc})") from exc
    n = len(res.t)
    if res.q.ndim != 2 or res.q.shape[0] != n or n == 0:
        raise RunFileError(f"{path}: q has shape {res.q.shape} for {n} samples; expected ({n}, n) with n >= 1")
    return res


def robot_for_run(res: SimulationResult, path, robot: str | Robot | None = None) -> Robot:
    """The robot a run belongs to: ``robot`` if given (checked against the run's joints),
    else the one named in the run's info, else the first of :data:`rac.robot.registry.RUN_FILE_ROBOTS` whose
    joint names match (joints the run lacks are locked at neutral).

    Raises:
        RunFileError: the run's joints are not the robot's, or no robot matches.
    """
    names = list(res.joint_names)
    n = res.q.shape[1]

    def fits(r: Robot) -> bool:
        return r.nq == n and (not names or r.joint_names == names)

    def load(src) -> Robot:
        r = load_robot(src)
        extra = [j for j in r.joint_names if j not in names]
        if names and extra and len(r.joint_names) - len(extra) == len(names):
            r = load_robot(src, locked_joints=extra)  # a run with some joints locked (at neutral)
        return r

    if robot is not None or res.info.get("robot"):
        src = robot if robot is not None else res.info["robot"]
        r = src if isinstance(src, Robot) else load(src)
        if not fits(r):
            raise RunFileError(
                f"{path} is a run of another robot: its joints are {names or f'{n} unnamed joints'}, "
                f"{r.name} has {r.joint_names}")
        return r
    for name in RUN_FILE_ROBOTS:
        try:
            r = load(name)
        except RacError:  # pragma: no cover - an example-robot-data without this robot
            continue
        if fits(r):
            return r
    raise RunFileError(f"{path}: no known robot has the joints {names}; give the robot (rac view {path} --robot NAME)")
