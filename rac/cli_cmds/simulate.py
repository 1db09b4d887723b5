"""The ``rac simulate`` command."""

from __future__ import annotations

from ..viz.live import add_view_argument, start_view
from ._args import finite_float, nonnegative_float, nonzero_float, positive_float


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="the adaptive law on any arm, tracking a circle around its start")
    p.add_argument("robot", help="'rpr', a URDF path or an example-robot-data name")
    p.add_argument("--frame", required=True, help="controlled frame, e.g. panda_hand_tcp")
    p.add_argument("--task", choices=["planar", "position"], default="position")
    p.add_argument("--lock", nargs="*", help="joints to lock at their neutral position")
    p.add_argument("--q0", type=finite_float, nargs="*", help="initial joint positions (default: neutral)")
    p.add_argument("--radius", type=positive_float, default=0.05, help="circle radius, m (default 0.05)")
    p.add_argument("--period", type=positive_float, default=4.0, help="circle period, s (default 4)")
    p.add_argument("--duration", type=positive_float, default=2.0, help="simulated time, s (default 2)")
    p.add_argument("--kr", type=positive_float, default=100.0, help="K_r = kr * M(q0), 1/s (default 100)")
    p.add_argument("--gamma-inv", dest="gamma_inv", type=positive_float, default=0.02,
                   help="Gamma^-1 (scalar, default 0.02)")
    p.add_argument("--gamma", type=positive_float, default=10.0, help="gamma of eq. (9), 1/s (default 10)")
    p.add_argument("--lam", type=nonzero_float, default=-1.0, help="lambda of eq. (9) (default -1)")
    p.add_argument("--theta-scale", dest="theta_scale", type=finite_float, default=0.8,
                   help="theta_hat(0) = scale * the URDF's base parameters (default 0.8)")
    p.add_argument("--payload", type=nonnegative_float, default=0.0, help="extra mass at the frame in the plant, kg")
    p.add_argument("--weighting", choices=["paper", "constant"], default="paper",
                   help="w_t of section 6.6 (default) or w_t = 1")
    p.add_argument("--no-adapt", action="store_true", help="freeze theta_hat (section 6.4)")
    p.add_argument("--out", help="save the run as .npz")
    add_view_argument(p)
    p.set_defaults(func=run)


def run(a) -> int:
    import numpy as np

    from ..controllers import AdaptiveController
    from ..objectives import Quadratic
    from ..sim import PinocchioPlant
    from ..regressor import PinocchioRegressor
    from ..robot import load_robot
    from ..sim import simulate
    from ..tasks import make_task
    from ..trajectories import Circle
    from ..weighting import Constant, PaperWeighting

    from ..errors import SimulationDivergedError
    from ..io import check_output_file
    from ..progress import Progress
    from ..sim.excursions import limit_excursions, summary

    out = check_output_file(a.out, "--out", suffix=".npz") if a.out else None  # before any work
    robot = load_robot(a.robot, locked_joints=a.lock or ())
    q0 = robot.neutral() if a.q0 is None else robot.check_q(a.q0, "--q0")
    task = make_task(a.task, robot, a.frame)
    if a.task == "pose":
        raise SystemExit("rac simulate: the pose task needs an SE3 path; use the Python API (rac.FromCallable)")
    x0 = task.value(q0)
    offset = np.zeros_like(x0)
    offset[0] = a.radius
    traj = Circle(center=tuple(x0 - offset), radius=a.radius, period=a.period)
    reg = PinocchioRegressor(robot)
    theta = reg.parameters_of(robot)
    ctrl = AdaptiveController(
        task, traj, reg, K_r=a.kr * robot.mass_matrix(q0), Gamma_inv=a.gamma_inv, gamma=a.gamma, lam=a.lam,
        objective=Quadratic(q0, 1.0), weighting=PaperWeighting() if a.weighting == "paper" else Constant(),
        theta_hat0=a.theta_scale * theta, adapt=not a.no_adapt,
    )
    plant = PinocchioPlant(robot, payload_mass=a.payload, payload_frame=a.frame)
    quiet = getattr(a, "quiet", False)
    failure = None
    view = start_view(a, robot, trajectory=traj, duration=a.duration, q0=q0, frame=a.frame)
    with Progress(f"simulate {robot.name}", a.duration, enabled=False if quiet else None) as progress:
        try:
            res = simulate(ctrl, plant, q0, duration=a.duration, on_sample=view.chain(progress))
        except (SimulationDivergedError, KeyboardInterrupt) as exc:
            failure, res = exc, getattr(exc, "partial", None)
    if failure is not None:
        if out is not None and res is not None:
            failure.rac_note = f"wrote what it computed to {res.save(out)} (info \"complete\": false)"
        raise failure
    view.finish()
    en = np.linalg.norm(res.e, axis=1)
    print(f"{robot.name}: {a.task} task at {a.frame}, n = {robot.nq}, {reg.n_params} base parameters")
    print(f"|e| max {en.max():.3e} m, final {en[-1]:.3e} m; V {res.V[0]:.4g} -> {res.V[-1]:.4g}; "
          f"{res.info['wall_time_s']:.1f} s wall")
    print(f"limits: {summary(limit_excursions(res, plant))}")
    if out is not None:
        print(f"wrote {res.save(out)}")
    return 0
