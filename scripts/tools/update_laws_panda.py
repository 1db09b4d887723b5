"""The Panda figures of docs/update-laws.md: identification on the MuJoCo plant with the extra columns.

Panda, position task at panda_hand_tcp, the README's 0.1 m circle (period 4 s), MuJoCo plant at
1 kHz with armature 0.1 kg m², damping 0.5 N m s/rad, Coulomb friction 0.05 N m and a 1 kg payload
the model does not have, θ̂(0) = 0, the regressor [Y_RBD | armature | viscous | coulomb] on its base
set, the implicit update. The plant's Coulomb friction is MuJoCo's ``frictionloss`` constraint or the
smooth law f tanh(q̇/ε) the regressor's column models (``--friction-model``). Prints per law the
base-parameter error ‖θ̂ - θ‖/‖θ‖ at 5, 10, 20 s, the same without joint 7's viscous friction (the
one parameter the path does not excite: the TCP lies on joint 7's axis, so the position task leaves
joint 7 to the null-space objective, which holds it still), the first time the error stays below
10 %, the RMS tracking error over the last 5 s and each armature and friction estimate against the
truth. ``--noise`` adds white noise (rad/s) to the q̇ the controller reads.
Usage: ``python scripts/tools/update_laws_panda.py [--duration 20] [--laws gradient,composite]
[--friction-model smooth] [--noise 0.001] [--order 2] [--task pose] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from rac.experiments.arm import ArmConfig, build, execute

#: the parameter the README's circle does not excite (module docstring)
UNEXCITED = "panda_joint7:viscous"


def run(law: str, duration: float, kp: float, kc: float, stack: int, friction_model: str, noise: float,
        order: int = 1, task: str = "position") -> dict:
    """One run's figures (a JSON-ready dict)."""
    cfg = ArmConfig("panda", task=task, plant="mujoco", rate=1000.0, armature=0.1, damping=0.5, friction=0.05,
                    payload=1.0, friction_model=friction_model, theta_scale=0.0, duration=duration, law=law,
                    update="implicit",
                    law_k_p=kp, law_k_c=kc, law_stack=stack, noise_qd=noise, law_filter_order=order,
                    columns=("armature", "viscous", "coulomb")).resolved()
    ctrl, plant, q0, extras = build(cfg)
    wall = time.perf_counter()
    out = execute(cfg, ctrl, plant, q0, extras)
    wall = time.perf_counter() - wall
    res, m = out.result, out.metrics
    inner = getattr(ctrl, "inner", ctrl)
    names = list(inner.regressor.names)
    theta = np.asarray(m["theta_true"])
    th = res.theta_hat[:, :inner.n_params]
    keep = np.array([nm != UNEXCITED for nm in names])
    rel = np.linalg.norm(th - theta, axis=1) / np.linalg.norm(theta)
    rel_x = np.linalg.norm((th - theta)[:, keep], axis=1) / np.linalg.norm(theta[keep])
    times = (5.0, 10.0, duration)
    at = lambda r: {f"{T:g}": float(r[min(int(round(T * 1000)), len(r) - 1)]) for T in times}  # noqa: E731
    above = np.flatnonzero(rel > 0.10)
    t10 = 0.0 if not above.size else (float(res.t[above[-1] + 1]) if above[-1] + 1 < len(rel) else None)
    # the plant's friction force against the column's f tanh(q̇/ε), and its damping against -D q̇, at every
    # sample: MuJoCo evaluated at the recorded (q, q̇, τ) (frictionloss: qfrc_constraint; smooth: in qfrc_passive)
    import mujoco

    mm, dd = plant.mj_model, mujoco.MjData(plant.mj_model)
    fric = np.empty_like(res.qd)
    passive = np.empty_like(res.qd)
    for k in range(len(res.t)):
        plant._set(dd, float(res.t[k]), res.q[k], res.qd[k], res.tau[k])
        plant._call(mujoco.mj_forward, mm, dd)
        passive[k] = dd.qfrc_passive + plant.damping * res.qd[k]
        fric[k] = dd.qfrc_constraint + passive[k]
    column = -plant.friction * np.tanh(res.qd / plant.coulomb_eps)
    extra = {nm: {"true": float(theta[i]), "estimate": float(th[-1, i]),
                  "rel_error": float(abs(th[-1, i] - theta[i]) / abs(theta[i]))}
             for i, nm in enumerate(names) if nm.split(":")[1] in ("armature", "viscous", "coulomb")}
    return {"law": law, "k_p": kp, "k_c": kc, "stack": stack, "friction_model": friction_model, "noise_qd": noise,
            "filter_order": order,
            "duration": duration, "n_params": len(names), "rel_error": at(rel), "rel_error_excited": at(rel_x),
            "below_10pct_from": t10, "e_rms_last_5s": m["e_rms_last_5s"], "task": task,
            "e_position_rms_last_5s": m.get("e_position_rms_last_5s", m["e_rms_last_5s"]),
            "qd_rms": np.sqrt(np.mean(res.qd ** 2, axis=0)).tolist(),
            "qd7_rms": float(np.sqrt(np.mean(res.qd[:, 6] ** 2))),
            "coulomb_mismatch_rms": np.sqrt(np.mean((fric - column) ** 2, axis=0)).tolist(),
            "damping_mismatch_max": float(np.abs(passive - (column if friction_model == "smooth" else 0.0)).max()),
            "extras": extra, "wall_s": wall}


def task_label(r: dict) -> str:
    return "" if r["task"] == "position" else r["task"] + " task, "


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--laws", default="gradient,composite,concurrent")
    ap.add_argument("--kp", type=float, default=10.0)
    ap.add_argument("--kc", type=float, default=1e4)
    ap.add_argument("--stack", type=int, default=30)
    ap.add_argument("--friction-model", default="smooth", choices=("smooth", "frictionloss"))
    ap.add_argument("--noise", type=float, default=0.0, help="white noise on the q̇ the controller reads, rad/s")
    ap.add_argument("--order", type=int, default=1, help="the law's filter_order (1 or 2)")
    ap.add_argument("--task", default="position", choices=("position", "pose"),
                    help="pose: the circle with the TCP's orientation held (moves joint 7)")
    ap.add_argument("--json", default=None, help="append each run's figures to this JSON-lines file")
    args = ap.parse_args()
    for law in args.laws.split(","):
        r = run(law, args.duration, args.kp, args.kc, args.stack, args.friction_model, args.noise, args.order,
                args.task)
        print(f"{law} [{task_label(r)}{r['friction_model']}, order {r['filter_order']}, noise {r['noise_qd']:g}] "
              f"p = {r['n_params']}  rel err at "
              + "/".join(f"{v:.4f}" for v in r["rel_error"].values()) + "  without "
              + UNEXCITED + ": " + "/".join(f"{v:.4f}" for v in r["rel_error_excited"].values())
              + f"  below 10% from t = {r['below_10pct_from']}  RMS|e| last 5 s = {r['e_rms_last_5s']:.3e} m"
              f"  RMS qd7 = {r['qd7_rms']:.2e} rad/s  ({r['wall_s']:.0f} s wall)", flush=True)
        fmt = lambda key: " ".join(f"{v:.2e}" for v in r[key])  # noqa: E731
        print(f"    RMS qd per joint {fmt('qd_rms')} rad/s; friction force - f tanh(qd/eps) RMS per joint "
              f"{fmt('coulomb_mismatch_rms')} N m; passive + D qd (- smooth friction) max "
              f"{r['damping_mismatch_max']:.1e} N m")
        for nm, v in r["extras"].items():
            print(f"    {nm:24s} true {v['true']:.4f}  estimate {v['estimate']:.4f}  ({100 * v['rel_error']:.1f} %)")
        if args.json:
            with open(args.json, "a") as fh:
                fh.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
