"""The paper's figures 2–14 from a section 6 run, as PNG files (needs matplotlib, the ``plots`` extra).

:func:`write_figures` writes one file per paper figure, named after its number
(``fig02_…png`` … ``fig14_…png``; Fig. 13 has three parts a, b, c):

====== ===================================================== ======================
figure  content                                                run
====== ===================================================== ======================
2       the arm tracing the circle, strobed every 0.25 s        ``adaptive``, first lap
3       v_s = λ N_Jᵀ∇H and q versus arc length s               ``zero_dynamics``
4, 5    joints; tracking error e                                ``nonadaptive``
6, 7, 8 error; â; torques                                       ``ns_p5``
9, 10   error; â                                                ``ns_p200``
11, 12  joints; error                                           ``adaptive``
13a–c   θ̂1, θ̂2 / θ̂3, θ̂4 / θ̂5 and ‖θ̂‖ (the split is ours)     ``adaptive``
14      torques                                                 ``adaptive``
====== ===================================================== ======================

Importing this module raises ImportError when matplotlib is missing; the caller
(:func:`rac.experiments.section6.reproduce_all`) then skips the figures and says so.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..robot.rpr import R2, THETA_PAPER, to_paper  # noqa: E402

#: size and resolution of every figure (small files for the repository's docs)
FIGSIZE = (6.4, 4.0)
DPI = 80
JOINT_LABELS = ("$r_1$ (m)", r"$\phi_1$ (rad)", r"$\phi_2$ (rad)")
TORQUE_LABELS = (r"$\tau_1$ on $r_1$ (N)", r"$\tau_2$ on $\phi_1$ (N m)", r"$\tau_3$ on $\phi_2$ (N m)")


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _title(fig, text: str) -> None:
    fig.suptitle(text, fontsize=10)


def fig_strobe(res, path: Path, title: str, lap: float = 5.0, every: float = 0.25) -> Path:
    """Fig. 2: the RPR arm drawn every ``every`` s over the first lap, with x_d and x."""
    fig, ax = plt.subplots(figsize=(5.0, 5.0))
    first = res.t <= lap + 1e-9
    ax.plot(res.x_d[first, 0], res.x_d[first, 1], "k--", lw=1, label="desired circle $x_d$")
    ax.plot(res.x[first, 0], res.x[first, 1], "C3", lw=1, label="end effector $x$")
    idx = np.flatnonzero(first)[:: max(1, int(round(every / max(res.t[1] - res.t[0], 1e-12))))]
    for i in idx:
        r1, p1, p2 = to_paper(res.q[i])
        joint = r1 * np.array([np.cos(p1), np.sin(p1)])
        tip = joint + R2 * np.array([np.cos(p1 + p2), np.sin(p1 + p2)])
        ax.plot([0, joint[0]], [0, joint[1]], "C0", lw=1.2, alpha=0.6)
        ax.plot([joint[0], tip[0]], [joint[1], tip[1]], "C1", lw=1.2, alpha=0.6)
        ax.plot(*joint, "o", color="C0", ms=2)
    ax.plot(0, 0, "ks", ms=5)
    ax.plot([], [], "C0", label="prismatic link $r_1$")
    ax.plot([], [], "C1", label="link 2 ($r_2$ = 0.6 m)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    _title(fig, title)
    return _save(fig, path)


def fig_zero_dynamics(zd_arrays: dict, zd_block: dict, path: Path) -> Path:
    """Fig. 3: v_s versus s for each H centre (equilibria marked), and q(s)."""
    s = zd_arrays["s"]
    qp = zd_arrays["q_paper"]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    for k, (key, blk) in enumerate(zd_block["by_h_center"].items()):
        vs = zd_arrays[f"v_s_h{key}"]
        a1.plot(s, vs, f"C{k}", lw=1.2, label=f"$v_s$, H centred at $r_1$ = {key}")
        for e in blk["equilibria"]:
            a1.plot(e["s"], 0.0, "o" if e["stable"] else "x", color=f"C{k}", ms=5)
            if k == 0:
                a1.annotate(e["label"], (e["s"], 0.0), textcoords="offset points", xytext=(2, 6), fontsize=7)
    a1.axhline(0.0, color="k", lw=0.6)
    a1.axvline(0.0, color="grey", lw=0.6, ls=":")
    a1.set_ylabel(r"$v_s = \lambda N_J^T \nabla H$ = ds/dt")
    a1.legend(fontsize=7)
    a1.grid(alpha=0.3)
    for j in range(3):
        a2.plot(s, qp[:, j], f"C{j}", lw=1.2, label=JOINT_LABELS[j])
    a2.axhline(1.0, color="grey", lw=0.6, ls="--")
    a2.text(s[0], 1.02, "$l_1$ = 1 m", fontsize=7, color="grey")
    a2.axvline(0.0, color="grey", lw=0.6, ls=":")
    a2.set_xlabel("arc length s of the self-motion manifold (s = 0 at q(0))")
    a2.set_ylabel("q (m, rad)")
    a2.legend(fontsize=7, ncol=3)
    a2.grid(alpha=0.3)
    _title(fig, "Fig. 3: phase portrait of the zero dynamics (o attractive, x repelling) and q(s)")
    return _save(fig, path)


def _per_joint(t, y, labels, **label_kw):
    """(fig, axes): one panel per joint (paper order), y (N, 3) against t, shared time axis."""
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 5.0), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(t, y[:, j], f"C{j}", lw=1)
        ax.set_ylabel(labels[j], **label_kw)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    return fig, axes


def fig_joints(res, path: Path, title: str) -> Path:
    """Joint positions (paper order) versus time."""
    fig, axes = _per_joint(res.t, to_paper(res.q), JOINT_LABELS)
    axes[0].axhline(1.0, color="grey", lw=0.6, ls="--")
    axes[0].axhline(0.0, color="grey", lw=0.6, ls="--")
    _title(fig, title)
    return _save(fig, path)


def fig_error(res, path: Path, title: str) -> Path:
    """Tracking error e = x − x_d (mm) and |e| on a log scale versus time."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 5.0), sharex=True)
    a1.plot(res.t, 1e3 * res.e[:, 0], "C0", lw=1, label="$e_1$")
    a1.plot(res.t, 1e3 * res.e[:, 1], "C1", lw=1, label="$e_2$")
    a1.set_ylabel("e (mm)")
    a1.legend(fontsize=7)
    a1.grid(alpha=0.3)
    en = np.linalg.norm(res.e, axis=1)
    a2.semilogy(res.t, np.maximum(en, 1e-12), "k", lw=1)
    a2.set_ylabel("|e| (m)")
    a2.set_xlabel("t (s)")
    a2.grid(alpha=0.3, which="both")
    _title(fig, title)
    return _save(fig, path)


def fig_parameters(res, path: Path, title: str, indices=range(5), norm_bound: float | None = None) -> Path:
    """Estimates θ̂_i (or â_i) versus time, true values dashed."""
    fig, ax = plt.subplots(figsize=FIGSIZE)
    for i in indices:
        ax.plot(res.t, res.theta_hat[:, i], f"C{i}", lw=1, label=rf"$\hat\theta_{i + 1}$")
        ax.axhline(THETA_PAPER[i], color=f"C{i}", lw=0.8, ls="--")
    if norm_bound is not None:
        ax.plot(res.t, np.linalg.norm(res.theta_hat, axis=1), "k", lw=1, label=r"$\|\hat\theta\|$")
        ax.axhline(norm_bound, color="k", lw=0.8, ls=":", label=r"$\bar\theta$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("estimate (kg, kg m, kg m²)")
    ax.legend(fontsize=7, ncol=3)
    ax.grid(alpha=0.3)
    _title(fig, title + " (dashed: true values)")
    return _save(fig, path)


def fig_torques(res, path: Path, title: str) -> Path:
    """Joint torques versus time (paper order: τ on r1, φ1, φ2)."""
    fig, _ = _per_joint(res.t, to_paper(res.tau), TORQUE_LABELS, fontsize=8)
    _title(fig, title)
    return _save(fig, path)


def write_figures(out: str | Path, results: dict, zd_arrays: dict | None, metrics: dict) -> list[Path]:
    """Write every figure whose run is in ``results`` (and Fig. 3 if ``zd_arrays``); returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    exps = metrics.get("experiments", {})
    results = {k: r for k, r in results.items() if r is not None and len(r) > 1}

    def gains(name):
        g = exps.get(name, {}).get("gains", {})
        shown = {"P": "P", "lambda_s": "λ_s", "K_D": "K_D"}
        return ", ".join(f"{label} = {g[k]:g}" for k, label in shown.items() if isinstance(g.get(k), (int, float)))

    ad, na = results.get("adaptive"), results.get("nonadaptive")
    p5, p200 = results.get("ns_p5"), results.get("ns_p200")
    if ad is not None:
        files.append(fig_strobe(ad, out / "fig02_arm_tracing_circle.png",
                                "Fig. 2: the arm tracing the circle\n(our law, first lap, every 0.25 s)"))
    if zd_arrays is not None and "zero_dynamics" in metrics:
        files.append(fig_zero_dynamics(zd_arrays, metrics["zero_dynamics"], out / "fig03_zero_dynamics.png"))
    if na is not None:
        files.append(fig_joints(na, out / "fig04_nonadaptive_joints.png", "Fig. 4: joints, non-adaptive law"))
        files.append(fig_error(na, out / "fig05_nonadaptive_error.png", "Fig. 5: tracking error, non-adaptive law"))
    if p5 is not None:
        t = f"Niemeyer–Slotine, {gains('ns_p5')}"
        files.append(fig_error(p5, out / "fig06_ns_p5_error.png", f"Fig. 6: tracking error, {t}"))
        files.append(fig_parameters(p5, out / "fig07_ns_p5_parameters.png", f"Fig. 7: â, {t}"))
        files.append(fig_torques(p5, out / "fig08_ns_p5_torques.png", f"Fig. 8: torques, {t}"))
    if p200 is not None:
        t = f"Niemeyer–Slotine, {gains('ns_p200')}"
        files.append(fig_error(p200, out / "fig09_ns_p200_error.png", f"Fig. 9: tracking error, {t}"))
        files.append(fig_parameters(p200, out / "fig10_ns_p200_parameters.png", f"Fig. 10: â, {t}"))
    if ad is not None:
        t = r"our law, $\Gamma^{-1}$ = 5"
        tb = metrics.get("config", {}).get("theta_bar")
        files.append(fig_joints(ad, out / "fig11_adaptive_joints.png", f"Fig. 11: joints, {t}"))
        files.append(fig_error(ad, out / "fig12_adaptive_error.png", f"Fig. 12: tracking error, {t}"))
        files.append(fig_parameters(ad, out / "fig13a_adaptive_theta12.png", f"Fig. 13a: θ̂1, θ̂2, {t}", (0, 1)))
        files.append(fig_parameters(ad, out / "fig13b_adaptive_theta34.png", f"Fig. 13b: θ̂3, θ̂4, {t}", (2, 3)))
        files.append(fig_parameters(ad, out / "fig13c_adaptive_theta5.png", f"Fig. 13c: θ̂5 and ‖θ̂‖, {t}", (4,),
                                    norm_bound=tb))
        files.append(fig_torques(ad, out / "fig14_adaptive_torques.png", f"Fig. 14: torques, {t}"))
    return files
