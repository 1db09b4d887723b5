"""rac.hw.franka against franka-sim: the real FCI protocol (pylibfranka client, a simulation server).

Each class starts its own server on port 1337 (pylibfranka dials only that port) from the
server's virtual environment (franka-sim pins numpy 1.26, so it cannot share rac's): the one
``RAC_FRANKA_SIM`` names (its ``bin`` directory; ``.ci/run`` exports it), else
``.venv-franka-sim/bin`` of this checkout. The server runs offline on an MJCF generated here
from the FR3 URDF franka-sim serves (``scripts/tools/franka_sim_mjcf.py``), and is stopped when
the class ends, also on failure. Without the server or pylibfranka the tests skip, except
under CI (``CI`` set), where they fail with the reason (the server's log tail if it would not
start).

The watchdog's overrun threshold is 0.25 s here, not the 5 ms default: on this shared 2-core
machine the 1 kHz loop overruns whenever the machine is busy, and the tests check behaviour,
not timing (the loop figures are printed by ``rac franka`` and quoted in docs/franka.md). The
enforced-limit tests warm up (0.5 s ramp, then 1 s of steady control) before the event they
provoke, and each enforcement flag has its own server, so that a lagging physics under load
is not mistaken for a client fault.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CI = bool(os.environ.get("CI"))
OVERRUN = 0.25  # s: a hang guard on a loaded machine (see the module docstring)


def _missing(why: str):
    if CI:
        pytest.fail(f"franka-sim tests cannot run under CI: {why}")
    pytest.skip(why)


def _server_bin() -> Path:
    env = os.environ.get("RAC_FRANKA_SIM")
    b = Path(env) if env else ROOT / ".venv-franka-sim" / "bin"
    if not (b / "run-franka-sim-server").is_file():
        _missing(f"no franka-sim server in {b} (python3 -m venv .venv-franka-sim && "
                 ".venv-franka-sim/bin/pip install franka-sim; or set RAC_FRANKA_SIM to its bin directory)")
    try:
        import pylibfranka  # noqa: F401
    except ImportError:
        _missing("pylibfranka is not installed (pip install -e '.[franka]')")
    return b


def _port_busy() -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", 1337)) == 0


def _tail(log: Path, n: int = 30) -> str:
    try:
        return "\n".join(log.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


@pytest.fixture(scope="session")
def fr3(tmp_path_factory):
    """(the FR3 URDF franka-sim serves, the offline MJCF generated from it)."""
    b = _server_bin()
    py = b / "python"
    urdf = subprocess.run([str(py), "-c", "import franka_sim, pathlib; "
                           "print(pathlib.Path(franka_sim.__file__).parent / 'models' / 'fr3.urdf')"],
                          capture_output=True, text=True, timeout=120)
    if urdf.returncode != 0:
        pytest.fail(f"franka-sim does not import in {b}: {urdf.stderr[-2000:]}")
    urdf_path = Path(urdf.stdout.strip())
    mjcf = tmp_path_factory.mktemp("franka") / "fr3_offline.xml"
    gen = subprocess.run([str(py), str(ROOT / "scripts" / "tools" / "franka_sim_mjcf.py"), str(urdf_path), str(mjcf)],
                         capture_output=True, text=True, timeout=300)
    if gen.returncode != 0:
        pytest.fail(f"the offline MJCF could not be generated: {gen.stderr[-2000:]}")
    return urdf_path, mjcf


def _start_server(fr3, tmp: Path, *flags: str):
    """Start a server on 1337 with ``flags``; returns (process, log). Fails with the log tail if it does not come up."""
    b = _server_bin()
    if _port_busy():
        pytest.fail("port 1337 is taken (another franka-sim or robot server is running here): stop it first")
    log = tmp / "server.log"
    env = dict(os.environ, FR3_MJCF=str(fr3[1]))
    with open(log, "wb") as f:
        proc = subprocess.Popen([str(b / "run-franka-sim-server"), "--no-gripper", "--physics", "mujoco",
                                 "--port", "1337", *flags], stdout=f, stderr=subprocess.STDOUT, env=env,
                                cwd=tmp, start_new_session=True)
    deadline = time.monotonic() + 180.0  # hang guard: ~2 s on an idle machine
    while True:
        if proc.poll() is not None:
            pytest.fail(f"franka-sim exited with status {proc.returncode}; log tail:\n{_tail(log)}")
        ok = subprocess.run([str(b / "franka-sim-check"), "--port", "1337"], capture_output=True, timeout=120)
        if ok.returncode == 0:
            return proc, log
        if time.monotonic() > deadline:
            _stop_server(proc)
            pytest.fail(f"franka-sim did not answer on port 1337 within 180 s; log tail:\n{_tail(log)}")
        time.sleep(0.5)


def _stop_server(proc) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)


def _server_fixture(*flags):
    @pytest.fixture(scope="class")
    def server(fr3, tmp_path_factory):
        proc, log = _start_server(fr3, tmp_path_factory.mktemp("server"), *flags)
        try:
            yield log
        finally:
            _stop_server(proc)
    return server


def _fr3_robot(fr3):
    from rac.robot import load_robot

    return load_robot(str(fr3[0]))


def _arm(fr3):
    from rac.hw.franka import FrankaArm

    return FrankaArm("127.0.0.1", _fr3_robot(fr3))


def _controller(arm, **kw):
    from rac.experiments.arm import ArmConfig
    from rac.experiments.franka import franka_controller

    cfg = ArmConfig(robot=str(arm.robot.urdf_path), frame="link8", radius=0.03, period=4.0, kr=50.0, gamma_inv=0.005,
                    weighting="constant", update="implicit", **kw)
    return franka_controller(cfg, np.array(arm.read().q))[0]


def _rac(*args) -> int:
    from rac.cli import main

    return main(list(args))


tracking_server = _server_fixture()
comm_server = _server_fixture("--enforce-comm-constraints")
rate_server = _server_fixture("--enforce-motion-limits")


class TestTracking:
    def test_model_check_accepts_the_arm_and_refuses_a_panda(self, tracking_server, fr3):
        """The FR3 URDF is the served model (Jacobian and gravity agree to rounding); a Panda model
        has the same kinematics but other masses, and is refused by name before anything moves."""
        from rac.errors import RobotModelMismatchError
        from rac.hw.franka import FrankaArm
        from rac.robot import load_robot

        with _arm(fr3) as arm:
            assert arm.checks["jacobian_max_difference"] < 1e-9
            assert arm.checks["gravity_max_difference_nm"] < 1e-6
        panda = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
        with pytest.raises(RobotModelMismatchError, match="gravity torques differ"):
            FrankaArm("127.0.0.1", panda)

    def test_adaptive_circle_tracks_and_the_recording_replays(self, tracking_server, fr3, tmp_path):
        """`rac franka` on a 3 cm circle (8 s, θ̂(0) = 0.8 θ, the defaults): the RMS of |e| over the
        last 5 s is below 10 mm and within a factor 2 of the figure docs/franka.md publishes
        (4.1 mm at load 13; measured 4.0-4.3 mm in five runs; franka-sim's armature 0.1 and
        damping 0.5 are unknown to the law); the peak stays below 30 mm (measured 6.2-16.6 mm: it
        depends on the machine's load, a late cycle holding the torque for a few ms). The run file
        loads as a rac result whose recorded x is the FR3's forward kinematics of the recorded q
        (what a replay draws)."""
        import json

        from pages import si_values, table

        from rac.task.tasks import make_task
        from rac.viz.runfile import load_run

        out = tmp_path / "run"
        status = _rac("franka", "--host", "127.0.0.1", "--confirm", "--robot", str(fr3[0]), "--overrun", str(OVERRUN),
                      "--duration", "8", "--out", str(out))
        assert status == 0
        doc = json.loads((out / "metrics.json").read_text())
        m = doc["experiments"]["franka"]
        assert doc["complete"] is True
        page_max, page_rms = si_values(table("franka", "figure", "value").cell(
            "tracking error: max / RMS over the last 5 s", "value"))
        assert m["e_rms_last_5s"] < 2 * page_rms and m["e_rms_last_5s"] < 0.010
        assert m["e_max"] < 30e-3  # the peak depends on the load (a late cycle holds the torque): a bound, not a figure
        assert m["e_rms_window_s"] == pytest.approx(5.0, abs=2e-3)
        for k in ("loop_period_mean_s", "loop_period_p99_s", "loop_period_max_s", "command_success_rate"):
            assert np.isfinite(m[k])
        assert 0.0 < m["command_success_rate"] <= 1.0
        assert m["loop_period_mean_s"] >= 0.999e-3  # the robot's clock: 1 ms cycles, longer when packets are lost
        res = load_run(out / "run.npz")
        assert len(res) > 7000 and res.joint_names == [f"joint{i}" for i in range(1, 8)]
        task = make_task("position", _fr3_robot(fr3), "link8")
        for k in (0, len(res) // 2, len(res) - 1):
            np.testing.assert_allclose(res.x[k], task.value(res.q[k]), atol=1e-12)
        # what was written is the controller's τ less the gravity the robot adds, ramped and rate
        # limited: replayed through a fresh shaper, sample by sample (under load a lost packet makes
        # τ jump by a few N m, which only the limiter keeps from the robot)
        from rac.hw.command import CommandShaper

        cmd, g = res.signals["tau_command"], res.signals["gravity"]
        shaper = CommandShaper(7, ramp_time=0.5)
        replay = np.array([shaper.shape(t, tau - gk) for t, tau, gk in zip(res.t, res.tau, g)])
        np.testing.assert_allclose(cmd, replay, rtol=0, atol=1e-12)
        fr3_model = _fr3_robot(fr3)
        np.testing.assert_allclose(g[::500], [fr3_model.gravity(q) for q in res.q[::500]], atol=1e-12)  # ĝ = g(q)

    def test_watchdog_stops_on_a_limit_excess_and_the_robot_stays_usable(self, tracking_server, fr3):
        """A command that would exceed joint 5's 12 N m effort limit is never clamped: the watchdog
        stops (zero torque, motion finished) and says which joint; the robot takes a new motion."""
        from rac.errors import CommandLimitError

        push = lambda t, tau: tau + np.where(np.arange(7) == 4, 30.0 * (t > 0.7), 0.0)  # noqa: E731
        with _arm(fr3) as arm:
            with pytest.raises(CommandLimitError, match="joint5") as err:
                arm.run(_controller(arm), 3.0, overrun=OVERRUN, command_hook=push)
        part = err.value.partial
        assert part is not None and not part.info["complete"] and 0.7 < part.t[-1] < 1.0
        assert np.abs(part.signals["tau_command"][-1, 4] + part.signals["gravity"][-1, 4]) <= 12.0
        with _arm(fr3) as again:
            res = again.run(_controller(again), 0.3, overrun=OVERRUN)
        assert res.info["complete"]

    def test_a_controller_exception_stops_the_robot(self, tracking_server, fr3):
        from rac.errors import ControllerFailedError

        with _arm(fr3) as arm:
            ctrl = _controller(arm)
            step = ctrl.step

            def failing(t, q, qd, dt):
                if t > 0.2:
                    raise ZeroDivisionError("injected")
                return step(t, q, qd, dt)

            ctrl.step = failing
            with pytest.raises(ControllerFailedError, match="injected") as err:
                arm.run(ctrl, 2.0, overrun=OVERRUN)
        assert isinstance(err.value.__cause__, ZeroDivisionError)
        assert 0.2 < err.value.t < 0.3 and err.value.partial.t[-1] < err.value.t  # recorded up to the failure

    def test_ctrl_c_stops_the_robot_and_keeps_the_record(self, tracking_server, fr3):
        """A KeyboardInterrupt inside the loop (Ctrl-C lands wherever Python runs) stops the robot,
        re-raises with the run so far, and leaves the robot ready for the next motion."""
        with _arm(fr3) as arm:
            ctrl = _controller(arm)
            step = ctrl.step

            def interrupted(t, q, qd, dt):
                if t > 0.3:
                    raise KeyboardInterrupt
                return step(t, q, qd, dt)

            ctrl.step = interrupted
            with pytest.raises(KeyboardInterrupt) as err:
                arm.run(ctrl, 2.0, overrun=OVERRUN)
        part = err.value.partial
        assert not part.info["complete"] and "interrupted" in part.info["reason"] and 0.25 < part.t[-1] <= 0.3
        with _arm(fr3) as again:
            assert again.run(_controller(again), 0.2, overrun=OVERRUN).info["complete"]

    def test_confirmation_is_required(self, tracking_server, fr3, capsys):
        assert _rac("franka", "--host", "127.0.0.1", "--robot", str(fr3[0])) == 2
        assert "--confirm" in capsys.readouterr().err


class TestCommunicationConstraints:
    def test_a_client_stall_is_the_robots_communication_constraints_violation(self, comm_server, fr3):
        """A 100 ms stall in the controller (≥ 20 lost cycles) after a 1 s warm-up: the robot aborts
        with communication_constraints_violation, rac reports it by name with the run up to there."""
        from rac.errors import RobotReflexError

        with _arm(fr3) as arm:
            ctrl = _controller(arm)
            step, stalled = ctrl.step, []

            def stalling(t, q, qd, dt):
                if t > 1.0 and not stalled:
                    stalled.append(t)
                    time.sleep(0.1)
                return step(t, q, qd, dt)

            ctrl.step = stalling
            with pytest.raises(RobotReflexError, match="communication_constraints_violation") as err:
                arm.run(ctrl, 3.0, overrun=1.0)  # the robot, not rac's watchdog, must see this stall
            arm.device.automatic_error_recovery()
        assert "communication_constraints_violation" in err.value.errors
        part = err.value.partial
        assert part is not None and part.t[-1] >= 1.0 and not part.info["complete"]


class TestTorqueRate:
    def test_a_step_beyond_the_rate_limit_never_reaches_the_robot(self, rate_server, fr3):
        """A +3 N m step on joint 1 after a 1 s warm-up (3000 N m/s in one cycle): with the limiter the
        robot (enforcing its 1000 N m/s) accepts the run and every written increment is ≤ 1 N m per
        1 ms cycle, the step's first cycles rising at the limit; without it the same step is the robot's
        controller_torque_discontinuity. The run ends 0.1 s after the step, before the push moves the
        arm far (joint 1 is light: a held 8 N m reached its 2.62 rad/s velocity limit in 0.2 s)."""
        from rac.errors import RobotReflexError

        step = lambda t, tau: tau + np.where(np.arange(7) == 0, 3.0 * (t >= 1.0), 0.0)  # noqa: E731
        with _arm(fr3) as arm:
            res = arm.run(_controller(arm), 1.1, overrun=OVERRUN, command_hook=step)
        assert res.info["complete"]
        cmd, t = res.signals["tau_command"], res.t
        assert np.abs(np.diff(cmd, axis=0)).max() <= 1.0
        k = np.searchsorted(t, 1.0)
        # the step did arrive, at the limit: its first two cycles rise by exactly 999.999 N m/s x 1 ms
        np.testing.assert_allclose(np.diff(cmd[k - 1:k + 2, 0]), (1000.0 - 1e-3) * 1e-3, rtol=1e-9)
        with _arm(fr3) as arm:
            with pytest.raises(RobotReflexError, match="controller_torque_discontinuity"):
                arm.run(_controller(arm), 1.1, overrun=OVERRUN, command_hook=step, torque_rate_limit=None)
            arm.device.automatic_error_recovery()



def test_a_model_that_is_not_seven_franka_joints_is_refused_before_connecting():
    """Panda with its fingers (9 joints) and the paper's RPR arm are not a Franka's joint1..7."""
    from rac.errors import RobotModelMismatchError
    from rac.hw.franka import arm_joints
    from rac.robot import load_robot

    with pytest.raises(RobotModelMismatchError, match="joint1..7"):
        arm_joints(load_robot("panda"))
    with pytest.raises(RobotModelMismatchError, match="joint1..7"):
        arm_joints(load_robot("rpr"))
    prefix, names = arm_joints(load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"]))
    assert prefix == "panda_" and names[-1] == "panda_joint7"


def test_nothing_listening_is_a_connection_error():
    """No server on port 1337 (the classes above stopped theirs): a one-line RobotConnectionError."""
    from rac.errors import RobotConnectionError
    from rac.hw.franka import FrankaArm
    from rac.robot import load_robot

    _server_bin()  # pylibfranka is needed (fails under CI without it)
    if _port_busy():
        pytest.skip("a server is listening on port 1337 here")
    panda = load_robot("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    with pytest.raises(RobotConnectionError, match="port 1337"):
        FrankaArm("127.0.0.1", panda)
