"""The ``rac simulate`` command: a thin layer over :mod:`rac.experiments.arm`."""

from __future__ import annotations

from ._args import finite_float, nonnegative_float, nonzero_float, positive_float, positive_int

try:  # the live viewer (--view), where this rac has it
    from ._view import add_view_argument, start_view
except ImportError:
    add_view_argument = start_view = None

_TAIL = ("Defaults for the arms rac knows (rpr, panda, ur5, kinova): frame, q0, locked fingers; "
         "`rac simulate panda` alone runs one lap of a 0.1 m circle with theta_hat(0) = 0.8 x the URDF's values; "
         "`rac simulate rpr` runs the paper's arm on its task, circle and q(0) (section 6.2).")


def add_parser(sub) -> None:
    from ..experiments.arm import FRICTION_MODELS, OBJECTIVES, PATHS, PLANTS, TASKS, UPDATES

    p = sub.add_parser("simulate", help="the adaptive law on any arm: a path from its start, on a Pinocchio or "
                       "MuJoCo plant, continuous or sampled", description=_TAIL)
    p.add_argument("robot", help="panda, ur5, kinova (defaults known), rpr, another example-robot-data name, "
                   "or a URDF path")
    p.add_argument("--frame", help="controlled frame (default for known arms, e.g. panda_hand_tcp)")
    p.add_argument("--task", choices=TASKS, help="default position (rpr: planar, the paper's)")
    p.add_argument("--path", choices=PATHS, default="circle",
                   help="circle (--radius, --period), line or minjerk (--displacement in --move-time)")
    p.add_argument("--lock", nargs="*", help="joints to lock at their neutral position (default for known arms)")
    p.add_argument("--q0", type=finite_float, nargs="*",
                   help="initial joint positions (default: the arm's, else neutral)")
    p.add_argument("--radius", type=positive_float, help="circle radius, m (default 0.1; rpr: the paper's 0.2)")
    p.add_argument("--period", type=positive_float, help="circle period, s (default 4; rpr: the paper's 5)")
    p.add_argument("--displacement", type=finite_float, nargs="+", default=[0.1, 0.0, 0.0],
                   help="line/minjerk: goal - start, m (default 0.1 0 0)")
    p.add_argument("--move-time", dest="move_time", type=positive_float, default=2.0,
                   help="line/minjerk time, s (default 2)")
    p.add_argument("--duration", type=positive_float, help="simulated time, s (default 4; rpr: the paper's 10)")
    p.add_argument("--kr", type=positive_float, default=100.0, help="K_r = kr * M(q0), 1/s (default 100)")
    p.add_argument("--gamma-inv", dest="gamma_inv", type=positive_float, default=0.02,
                   help="Gamma^-1 (scalar, default 0.02)")
    p.add_argument("--gamma", type=positive_float, default=10.0, help="gamma of eq. (9), 1/s (default 10)")
    p.add_argument("--lam", type=nonzero_float, default=-1.0, help="lambda of eq. (9) (default -1)")
    p.add_argument("--objective", choices=OBJECTIVES, help="null-space H (default quadratic; rpr: the paper's H, "
                   "centred at r1 = 0.6)")
    p.add_argument("--objective-weight", dest="objective_weight", type=positive_float, default=1.0)
    p.add_argument("--theta-scale", dest="theta_scale", type=finite_float, default=0.8,
                   help="theta_hat(0) = scale * the URDF's base parameters (default 0.8; 0: from zero)")
    p.add_argument("--weighting", choices=["paper", "constant"], default="paper",
                   help="w_t of section 6.6 (default) or w_t = 1")
    p.add_argument("--w-max", dest="w_max", default="safe",
                   help="cap on w_t: 'safe' (rac.safe_w_max for --rate; default), a number, or 'none'")
    p.add_argument("--update", choices=UPDATES, default="explicit",
                   help="sampled theta_hat update: explicit (default) or implicit (no w_t cap needed)")
    p.add_argument("--singular", choices=["raise", "damped"], default="raise",
                   help="near a singular J: stop (default) or use the damped pseudo-inverse")
    p.add_argument("--no-adapt", action="store_true", help="freeze theta_hat (section 6.4)")
    p.add_argument("--law", choices=["gradient", "composite", "concurrent", "consistent"], default="gradient",
                   help="update law of theta_hat (default gradient, the paper's; docs: update-laws)")
    p.add_argument("--law-k-p", dest="law_k_p", type=positive_float,
                   help="--law composite/concurrent: prediction-error weight k_p (default 1)")
    p.add_argument("--law-k-c", dest="law_k_c", type=positive_float,
                   help="--law concurrent: history-stack weight k_c (default 1)")
    p.add_argument("--law-stack", dest="law_stack", type=positive_int,
                   help="--law concurrent: history-stack size (default 30)")
    p.add_argument("--law-filter-order", dest="law_filter_order", type=int, choices=[1, 2],
                   help="--law composite/concurrent: 1 (default) or 2 filters on the data pair (2 under noise)")
    p.add_argument("--columns", nargs="*", choices=["armature", "viscous", "coulomb"], default=[],
                   help="extra regressor columns (rotor inertia, viscous and Coulomb friction)")
    p.add_argument("--plant", choices=PLANTS, default="pinocchio")
    p.add_argument("--payload", type=nonnegative_float, default=0.0, help="extra mass at the frame in the plant, kg")
    p.add_argument("--payload-com", dest="payload_com", type=finite_float, nargs=3, metavar=("X", "Y", "Z"),
                   default=[0.0, 0.0, 0.0], help="where that mass is, m, in the frame's coordinates (default 0 0 0)")
    p.add_argument("--armature", type=nonnegative_float, default=0.0, help="plant rotor inertia, kg m^2")
    p.add_argument("--damping", type=nonnegative_float, default=0.0, help="plant joint damping, N m s/rad")
    p.add_argument("--friction", type=nonnegative_float, default=0.0,
                   help="plant Coulomb friction, N m (--plant mujoco)")
    p.add_argument("--friction-model", choices=FRICTION_MODELS, default="frictionloss",
                   help="how the MuJoCo plant applies it: its frictionloss constraint (default) or "
                        "f tanh(qdot/0.01), what the coulomb column models")
    p.add_argument("--torque-limits", dest="torque_limits", action="store_true",
                   help="the plant saturates tau at the URDF effort limits")
    p.add_argument("--torque-rate-limit", dest="torque_rate_limit", type=positive_float,
                   help="torque-rate limit, N m/s (libfranka: 1000; needs --rate)")
    p.add_argument("--no-anti-windup", dest="anti_windup", action="store_false",
                   help="with limits, keep adapting while the torque is clipped (default: freeze theta_hat)")
    p.add_argument("--rate", type=positive_float, help="sampled loop at this rate, Hz (default: the continuous ODE)")
    p.add_argument("--substeps", type=positive_int,
                   help="plant steps per sample period (default: the plant's: 2 RK4 steps on Pinocchio, 1 on MuJoCo)")
    p.add_argument("--out", help="output directory: run.npz and metrics.json")
    if add_view_argument is not None:
        add_view_argument(p)
    p.set_defaults(func=run)


def _config(a):
    from ..experiments.arm import ArmConfig

    w_max = a.w_max
    if w_max not in ("safe", None):
        w_max = None if w_max == "none" else float(w_max)
    return ArmConfig(
        robot=a.robot, frame=a.frame, locked_joints=None if a.lock is None else tuple(a.lock),
        q0=None if a.q0 is None else tuple(a.q0), task=a.task, path=a.path, radius=a.radius, period=a.period,
        displacement=tuple(a.displacement), move_time=a.move_time, duration=a.duration, kr=a.kr,
        gamma_inv=a.gamma_inv, gamma=a.gamma, lam=a.lam, objective=a.objective, objective_weight=a.objective_weight,
        weighting=a.weighting, w_max=w_max, update=a.update, singular=a.singular,
        theta_scale=a.theta_scale, adapt=not a.no_adapt, law=a.law, columns=tuple(a.columns), plant=a.plant,
        payload=a.payload, payload_com=tuple(a.payload_com), armature=a.armature, damping=a.damping,
        friction=a.friction, friction_model=a.friction_model,
        torque_limits=a.torque_limits, torque_rate_limit=a.torque_rate_limit, anti_windup=a.anti_windup,
        rate=a.rate, substeps=a.substeps, **_law_options(a),
    )


def _names(names, fractions, first):
    hits = [f"{nm} {fr:.0%} from {t:.3g} s" for nm, fr, t in zip(names, fractions, first) if fr > 0]
    return ", ".join(hits) if hits else "none"


def run(a) -> int:
    from ..experiments.arm import ExperimentConfigError
    from ..io import check_output_dir

    if not (a.w_max in ("safe", "none") or _positive_number(a.w_max)):
        raise ExperimentConfigError(f"--w-max must be 'safe', 'none' or a number > 0, got {a.w_max!r}")
    _check_law_options(a)
    out = check_output_dir(a.out, "--out") if a.out else None  # before any work
    return run_config(a, _config(a).resolved(), out)


#: the update laws each --law-* option applies to
LAW_OPTIONS = {"law_k_p": ("composite", "concurrent"), "law_k_c": ("concurrent",), "law_stack": ("concurrent",),
               "law_filter_order": ("composite", "concurrent")}


def _check_law_options(a) -> None:
    """A law's gain given with a law that has no such gain is a mistake, not an option to ignore."""
    from ..experiments.arm import ExperimentConfigError

    for name, laws in LAW_OPTIONS.items():
        if getattr(a, name, None) is not None and a.law not in laws:
            flag = "--" + name.replace("_", "-")
            raise ExperimentConfigError(f"{flag} applies to --law {' or '.join(laws)}, not --law {a.law}")


def _law_options(a) -> dict:
    """The --law-* options given (the others keep ArmConfig's defaults)."""
    return {name: getattr(a, name) for name in LAW_OPTIONS if getattr(a, name, None) is not None}


def run_config(a, cfg, out, names=None, before_run=None) -> int:
    """Build and run ``cfg`` (resolved), print the summary, write ``out`` (a checked directory or
    None); ``before_run(out)`` is called once the set-up succeeded (``rac run`` writes its
    experiment.toml there). Shared by ``rac simulate`` and ``rac run``."""
    from ..experiments.arm import build, execute
    from ..progress import Progress
    from ..sim.limits import summary

    ctrl, plant, q0, extras = build(cfg, names=names or {"q0": "--q0"})  # bad robots, frames, tasks fail here
    if before_run is not None:
        before_run(out)
    loop = "continuous (ODE)" if cfg.rate is None else f"sampled at {cfg.rate:g} Hz"
    quiet = getattr(a, "quiet", False)
    view = None
    if start_view is not None:
        view = start_view(a, ctrl.robot, trajectory=ctrl.trajectory, duration=cfg.duration, q0=q0, frame=cfg.frame,
                          title=f"{extras['robot']} \u00b7 {cfg.task} task at {cfg.frame} \u00b7 {type(ctrl).__name__}")
    with Progress(f"simulate {extras['robot']}", cfg.duration, enabled=False if quiet else None) as progress:
        try:
            on_sample = progress if view is None else view.chain(progress)
            run_ = execute(cfg, ctrl, plant, q0, extras, out=out, on_sample=on_sample)
        except KeyboardInterrupt as exc:
            if out is not None and getattr(exc, "partial", None) is not None:
                exc.rac_note = f"wrote what it computed to {out} (info \"complete\": false)"
            raise
        finally:
            if view is not None:
                view.finish()
    ex, m = run_.extras, run_.metrics
    print(f"{ex['robot']}: {cfg.task} task at {cfg.frame}, n = {ex['n']}, {ex['n_params']} base parameters; "
          f"{cfg.path} path; {cfg.plant} plant, {loop}")
    if "e_max" in m:  # (a run that failed at its first sample has no metrics)
        V = "" if m["lyapunov_initial"] is None else f"; V {m['lyapunov_initial']:.4g} -> {m['lyapunov_final']:.4g}"
        print(f"|e| max {m['e_max']:.3e}, final {m['e_final']:.3e}, "
              f"RMS over the last {m['e_rms_window_s']:.3g} s {m['e_rms_last_5s']:.3e}"
              f"{V}; {m['wall_time_s']:.1f} s wall")
        if m.get("theta_rel_error_final") is not None:
            print(f"law {cfg.law} ({ctrl.backend} step): |theta_hat - theta|/|theta| = "
                  f"{m['theta_rel_error_final']:.4f}, largest component error "
                  f"{m['theta_rel_error_max_component_final']:.3g}")
        lim, names = m["limits"], run_.result.joint_names
        print(f"limits: {summary(lim)}")
        print(f"outside position limits: {_names(names, lim['position']['fraction'], lim['position']['first_t'])}")
        print(f"above velocity limits: {_names(names, lim['velocity']['fraction'], lim['velocity']['first_t'])}")
        eff = lim["effort"].get("requested", lim["effort"])
        print(f"torque above effort limits{' (clipped)' if lim['effort']['enforced'] else ''}: "
              f"{_names(names, eff['fraction'], eff['first_t'])}")
    if run_.failure is not None:
        if out is not None:
            run_.failure.rac_note = f"wrote what it computed to {out} (info \"complete\": false)"
        raise run_.failure
    if out is not None:
        print(f"wrote {out / 'run.npz'} and {out / 'metrics.json'}" + (" (and experiment.toml)" if before_run else ""))
    return 0


def _positive_number(text) -> bool:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return False
    return v > 0 and v < float("inf")
