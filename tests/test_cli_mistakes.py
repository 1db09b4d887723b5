"""Mistakes a new user makes, answered as mistakes: exit status 2, one line ``rac: error: ...`` that names the
option (or the file), no traceback, and no work done first (nothing printed on stdout, nothing written).

Each row is a class of mistake found by trying rac as a new user (issue 19); the message fragments are the
parts a user needs to fix the command line, not the whole text."""

import os

import numpy as np
import pytest

import rac
from rac.cli import main
from rac.errors import RacError, ShapeError

MISTAKES = [
    # a URDF path that does not exist: "not found", not "give the controlled frame"
    (["simulate", "{tmp}/no_such_arm.urdf"], ["no_such_arm.urdf", "not found"]),
    # a robot rac does not know, without --frame: the advice names the CLI option
    (["simulate", "{tmp}/file"], ["--frame"]),
    # unlocking Panda's fingers changes n: say why the default q0 no longer fits, name --lock and --q0
    (["simulate", "panda", "--lock"], ["--lock", "--q0"]),
    # a start outside the joint range is a typo: refused before the run, naming --q0 and the joint
    (["simulate", "panda", "--q0", "10", "0", "0", "0", "0", "0", "0"], ["--q0[0] = 10", "panda_joint1"]),
    (["simulate", "panda", "--q0", "1", "2", "3"], ["--q0 must have shape (7,)"]),
    # more displacement values than the task has: not silently dropped
    (["simulate", "panda", "--path", "line", "--displacement", "1", "2", "3", "4"], ["--displacement", "give 3"]),
    # the advice is in the command's words (--plant mujoco, --rate), not the library's (plant='mujoco')
    (["simulate", "panda", "--friction", "0.1"], ["--friction", "--plant mujoco"]),
    (["simulate", "panda", "--torque-rate-limit", "1000"], ["--torque-rate-limit", "--rate"]),
    (["simulate", "panda", "--w-max", "abc"], ["--w-max"]),
    # a law's gain with a law that has none is not silently ignored
    (["simulate", "panda", "--law-k-c", "1e4"], ["--law-k-c applies to --law concurrent, not --law gradient"]),
    (["simulate", "panda", "--law", "composite", "--law-stack", "10"], ["--law-stack", "--law concurrent"]),
    (["simulate", "panda", "--law", "concurrent", "--law-k-p", "-1"], ["--law-k-p", "must be a finite number > 0"]),
    (["simulate", "panda", "--frame", "nope"], ["no frame 'nope'"]),
    (["simulate", "panda", "--lock", "nosuchjoint"], ["nosuchjoint"]),
    (["simulate", "ur5", "--task", "pose"], ["not redundant"]),
    (["simulate", "panda", "--objective", "paper"], ["objective 'paper'", "RPR"]),
    (["simulate", "panda", "--duration", "0.0005"], ["duration"]),
    (["simulate", "panda", "--duration", "1e9"], ["shorten --duration"]),
    (["simulate", "panda", "--out", "{tmp}/file"], ["--out"]),
    (["simulate", "panda", "--out", "/proc/no_such_dir/x"], ["--out", "cannot write"]),
    (["reproduce", "--out", "{tmp}/file"], ["--out"]),
    (["reproduce", "--out", "{tmp}/a", "--only", "nosuch"], ["nosuch", "only"]),
    (["view", "{tmp}/nosuch.npz"], ["nosuch.npz", "not found"]),
    (["view", "{tmp}/file"], ["file", "not a readable rac result"]),
    (["info", "nosuchrobot"], ["nosuchrobot"]),
    (["simulate"], ["robot"]),
]


@pytest.mark.parametrize("argv, fragments", MISTAKES, ids=[" ".join(a[:3]) for a, _ in MISTAKES])
def test_a_mistake_is_one_line_naming_the_option_exit_2_before_any_work(tmp_path, capsys, argv, fragments):
    (tmp_path / "file").write_text("not a directory, not a URDF, not a run")
    cwd = os.getcwd()
    os.chdir(tmp_path)  # a command that wrote anything would write it here
    try:
        status = main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    finally:
        os.chdir(cwd)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert status == 2, captured.err
    assert len(lines) == 1 and lines[0].startswith("rac: error: "), captured.err
    assert "Traceback" not in captured.err and "internal error" not in captured.err
    for fragment in fragments:
        assert fragment in lines[0]
    assert captured.out == ""  # nothing ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing was written


def test_advice_names_only_options_the_command_has():
    """A stalled integrator suggests --sigma-width and --method to rac reproduce, which has them, and
    neither to rac simulate, which has --rate instead (issue 19: `rac simulate panda --radius 5`)."""
    from rac.cli.main import _advised, build_parser
    from rac.errors import IntegratorStalledError
    from rac.sim._guards import STALL_ADVICE

    parser = build_parser()
    exc = IntegratorStalledError(0.1, "the step has collapsed").advise(*STALL_ADVICE)
    assert "sigma_width > 0" in str(exc) and "method='Radau'" in str(exc)  # the library's words
    sim = _advised(exc, parser, parser.parse_args(["simulate", "panda"]))
    rep = _advised(exc, parser, parser.parse_args(["reproduce", "--out", "x"]))
    assert "--rate 1000" in sim and "sigma" not in sim and "Radau" not in sim
    assert "--sigma-width" in rep and "--method Radau" in rep and "--rate" not in rep


def test_rac_simulate_rpr_runs_the_papers_arm_task_and_start(tmp_path, capsys):
    """`rac simulate rpr` (listed in --help) runs the planar task from the paper's q(0) on its circle: the
    error starts at |x(q0) - (0.83, 0.19)| (the paper's q(0) is 3.3 mm off its circle) and shrinks."""
    from rac.robot.rpr import Q0_PAPER, from_paper, paper_kinematics

    out = tmp_path / "run"
    assert main(["simulate", "rpr", "--duration", "1", "--quiet", "--out", str(out)]) == 0
    res = rac.SimulationResult.load(out / "run.npz") if hasattr(rac.SimulationResult, "load") else None
    text = capsys.readouterr().out
    assert "planar task at ee" in text and "n = 3" in text
    e0 = np.linalg.norm(paper_kinematics(from_paper(Q0_PAPER)) - [0.83, 0.19])
    if res is not None:
        np.testing.assert_allclose(res.q[0], from_paper(Q0_PAPER))
        assert np.linalg.norm(res.e[0]) == pytest.approx(e0, rel=1e-6)
        assert np.linalg.norm(res.e[-1]) < 0.25 * e0  # 0.49 mm after 1 s from 3.3 mm


def test_shaped_gains_takes_the_regressor_object_the_readme_shows():
    robot = rac.load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    reg = rac.PinocchioRegressor(robot)
    z = np.zeros(7)
    by_object = rac.shaped_gains(robot, q0, 1e-3, Y=reg)
    by_matrix = rac.shaped_gains(robot, q0, 1e-3, Y=reg.compute(q0, z, z, z))  # the documented probe: at rest
    assert by_object.Gamma_inv == by_matrix.Gamma_inv and by_object.Gamma_inv > 0
    with pytest.raises(RacError, match="Y must be a regressor matrix"):
        rac.shaped_gains(robot, q0, 1e-3, Y="panda")


class _ListTorque(rac.Controller):
    """A user's controller that returns τ as a list (or of the wrong length)."""

    def __init__(self, robot, length=None):
        super().__init__(robot)
        self.length = length

    def evaluate(self, t, q, qd, theta_hat):
        tau = [0.0] * self.n if self.length is None else np.zeros(self.length)
        return rac.ControllerOutput(tau=tau, theta_hat_dot=np.zeros(0))


@pytest.mark.parametrize("length, what", [(None, "a list of length 3"), (2, "shape (2,)")])
@pytest.mark.parametrize("driver", ["simulate", "simulate_sampled", "step"])
def test_a_users_controller_returning_a_bad_tau_is_named(driver, length, what):
    robot = rac.load_robot("rpr")
    ctrl = _ListTorque(robot, length)
    plant = rac.PinocchioPlant(robot)
    q0 = np.array([0.7, 0.3, -0.7])
    with pytest.raises(ShapeError) as err:
        if driver == "step":
            ctrl.step(0.0, q0, np.zeros(3), 1e-3)
        else:
            getattr(rac, driver)(ctrl, plant, q0, duration=0.01)
    msg = str(err.value)
    assert "_ListTorque" in msg and "tau" in msg and what in msg and "shape (3,)" in msg


@pytest.mark.slow
def test_erratum_10s_sigma_width_0_claim_is_what_the_command_does(tmp_path, capsys):
    """Erratum 10 says what `rac reproduce --only adaptive --sigma-width 0` does: it stops at t ≈ 0.015 s with
    the stall guard's message (it once said "more than 500000 integration steps (a few minutes)")."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "reproduction.md").read_text()
    claim = re.search(r"--sigma-width 0` stops at t ≈ ([0-9.]+) s within seconds: \"([^\"]+)\"", doc)
    assert claim, "erratum 10's claim not found"
    status = main(["reproduce", "--out", str(tmp_path / "o"), "--only", "adaptive", "--sigma-width", "0",
                   "--no-figures", "--quiet"])
    err = capsys.readouterr().err
    assert status == 3 and claim.group(2) in err
    t_stop = float(re.search(r"stopped at t = ([0-9.e-]+) s", err).group(1))
    assert t_stop == pytest.approx(float(claim.group(1)), abs=0.0006)
