"""The ``rac franka`` command: the adaptive law on a Franka arm over its FCI (rac.hw.franka)."""

from __future__ import annotations

from ._args import finite_float, positive_float

_TAIL = ("rac cannot tell a simulated robot (franka-sim) from a real one on the wire: a real arm moves, so the "
         "command refuses to start without --confirm. The path starts where the arm is; the command is ramped in "
         "over --ramp s, rate limited (1000 N m/s) and watched (docs: 'A Franka arm').")


def add_parser(sub) -> None:
    from ..experiments.arm import OBJECTIVES, UPDATES

    p = sub.add_parser("franka", help="the adaptive law on a Franka arm (FR3, Panda) through pylibfranka "
                       "(needs --confirm: the arm moves)", description=_TAIL)
    p.add_argument("--host", required=True, help="the robot's address (pylibfranka dials its port 1337)")
    p.add_argument("--confirm", action="store_true", help="confirm that the arm may move (required)")
    p.add_argument("--robot", default="panda", help="rac's model of the arm: panda (fingers locked) or the arm's "
                   "URDF path (an FR3: franka_description's fr3.urdf); checked against the robot's model")
    p.add_argument("--frame", help="controlled frame (default: panda_hand_tcp for panda, <prefix>link8 otherwise)")
    p.add_argument("--path", choices=("circle", "line", "minjerk"), default="circle")
    p.add_argument("--radius", type=positive_float, default=0.03, help="circle radius, m (default 0.03)")
    p.add_argument("--period", type=positive_float, default=4.0, help="circle period, s (default 4)")
    p.add_argument("--displacement", type=finite_float, nargs="+", default=[0.05, 0.0, 0.0],
                   help="line/minjerk: goal - start, m (default 0.05 0 0)")
    p.add_argument("--move-time", dest="move_time", type=positive_float, default=2.0)
    p.add_argument("--duration", type=positive_float, default=4.0, help="robot time, s (default 4)")
    p.add_argument("--kr", type=positive_float, default=50.0, help="K_r = kr * M(q0), 1/s (default 50)")
    p.add_argument("--gamma-inv", dest="gamma_inv", type=positive_float, default=0.005,
                   help="Gamma^-1 (default 0.005: 0.02 drifted into joint 6's effort limit against franka-sim)")
    p.add_argument("--gamma", type=positive_float, default=10.0)
    p.add_argument("--lam", type=finite_float, default=-1.0)
    p.add_argument("--objective", choices=OBJECTIVES, default="quadratic")
    p.add_argument("--objective-weight", dest="objective_weight", type=positive_float, default=1.0)
    p.add_argument("--theta-scale", dest="theta_scale", type=finite_float, default=0.8)
    p.add_argument("--weighting", choices=["paper", "constant"], default="constant",
                   help="w_t = 1 (default: slow, robust adaptation against unmodelled armature and friction) or "
                   "section 6.6's")
    p.add_argument("--update", choices=UPDATES, default="implicit")
    p.add_argument("--no-adapt", action="store_true", help="freeze theta_hat")
    p.add_argument("--gravity", choices=("urdf", "libfranka"), default="urdf",
                   help="the gravity the robot adds, removed from the command: rac's model (checked against the "
                   "robot's at connect; default) or libfranka's Model.gravity every cycle")
    p.add_argument("--ramp", type=positive_float, default=0.5, help="start ramp, s (default 0.5)")
    p.add_argument("--torque-rate-limit", dest="torque_rate_limit", type=positive_float, default=1000.0,
                   help="N m/s (default 1000, libfranka's)")
    p.add_argument("--lowpass", type=positive_float, help="low-pass cut-off on the command, Hz (default: none)")
    p.add_argument("--overrun", type=positive_float, default=0.005,
                   help="watchdog: stop when an iteration or the robot's period exceeds this, s (default 0.005)")
    p.add_argument("--out", help="output directory: run.npz and metrics.json")
    p.set_defaults(func=run)


def run(a) -> int:
    import numpy as np

    from ..errors import ConfirmationRequiredError, RobotError
    from ..experiments.arm import KNOWN_ARMS, ArmConfig
    from ..experiments.franka import franka_controller, franka_metrics, save_franka_run
    from ..hw.franka import FrankaArm, arm_joints
    from ..io import check_output_dir
    from ..robot import load_robot

    if not a.confirm:
        raise ConfirmationRequiredError("rac franka moves the arm at --host (rac cannot tell franka-sim from a real "
                                        "robot): clear its workspace, keep the user stop at hand, then pass --confirm")
    out = check_output_dir(a.out, "--out") if a.out else None  # before any work
    known = KNOWN_ARMS.get(a.robot)
    locked = tuple(known.locked_joints) if known is not None else ()
    robot = load_robot(a.robot, locked_joints=locked)
    prefix, _ = arm_joints(robot)
    frame = a.frame or (known.frame if known is not None else f"{prefix}link8")
    arm = FrankaArm(a.host, robot, gravity_tolerance=0.5 if a.gravity == "urdf" else None)
    q0 = np.array(arm.read().q)
    cfg = ArmConfig(robot=a.robot, frame=frame, locked_joints=locked, path=a.path, radius=a.radius, period=a.period,
                    displacement=tuple(a.displacement), move_time=a.move_time, duration=a.duration, kr=a.kr,
                    gamma_inv=a.gamma_inv, gamma=a.gamma, lam=a.lam, objective=a.objective,
                    objective_weight=a.objective_weight, weighting=a.weighting, update=a.update,
                    theta_scale=a.theta_scale, adapt=not a.no_adapt, rate=1000.0)
    ctrl, extras = franka_controller(cfg, q0)
    config = dict(cfg.to_dict(), q0=q0.tolist(), host=a.host, gravity=a.gravity, ramp=a.ramp,
                  torque_rate_limit=a.torque_rate_limit, lowpass=a.lowpass, overrun=a.overrun)
    print(f"{extras['robot']} at {a.host}: model checked ({arm.checks['jacobian_max_difference']:.2g} Jacobian, "
          f"{arm.checks['gravity_max_difference_nm']:.2g} N m gravity); {a.path} path at {frame}, {a.duration:g} s")
    try:
        res = arm.run(ctrl, a.duration, gravity=a.gravity, ramp_time=a.ramp, torque_rate_limit=a.torque_rate_limit,
                      lowpass_cutoff=a.lowpass, overrun=a.overrun)
    except (RobotError, KeyboardInterrupt) as exc:
        arm.close()
        partial = getattr(exc, "partial", None)
        if out is not None and partial is not None:
            save_franka_run(out, config, partial, exc if isinstance(exc, RobotError) else None)
            exc.rac_note = f"stopped the robot; wrote what it recorded to {out} (\"complete\": false)"
        else:
            exc.rac_note = "stopped the robot"
        raise
    arm.close()
    m = franka_metrics(res)
    print(f"|e| max {m['e_max']:.3e} m, RMS over the last {m['e_rms_window_s']:.3g} s {m['e_rms_last_5s']:.3e} m; "
          f"period mean {m['loop_period_mean_s'] * 1e3:.3f} ms, p99 {m['loop_period_p99_s'] * 1e3:.3f} ms, "
          f"max {m['loop_period_max_s'] * 1e3:.3f} ms; iteration mean {m['loop_iteration_mean_s'] * 1e6:.0f} us; "
          f"command success rate {m['command_success_rate']:.4f}")
    if out is not None:
        save_franka_run(out, config, res)
        print(f"wrote {out / 'run.npz'} and {out / 'metrics.json'}")
    return 0
