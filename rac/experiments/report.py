"""report.md of a section 6 run: one row per claim of the paper's section 6, then the errata.

Everything in the report is computed from the metrics dict that
:func:`rac.experiments.section6.reproduce_all` writes (so the report of any run, a
``--quick`` one included, says what that run measured). Each claim row has the
paper's words, our number, a verdict (``agrees``, ``partly``, ``disagrees``,
``not run``) and one sentence of why. The criteria used for words such as "bounded",
"slowly" or "acceptable" are stated in the row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .metrics import rms_window_s

AGREES, PARTLY, DISAGREES, NOT_RUN = "agrees", "partly", "disagrees", "not run"
#: ‖θ‖ of the paper's arm (section 6.2), for parameter-error ratios
THETA_NORM = float(np.linalg.norm([5.8, 3.09, 1.836, 0.5, 1 / 6]))


def _mm(x) -> str:
    return "n/a" if x is None else f"{1e3 * x:.3g} mm"


def _g(x, fmt=".3g") -> str:
    return "n/a" if x is None else format(x, fmt)


class _Claims:
    def __init__(self):
        self.rows = []

    def add(self, section, claim, measured, verdict, why):
        self.rows.append((section, claim, measured, verdict, why))

    def table(self) -> str:
        lines = ["| # | section | the paper says | we measure | verdict | why |", "|---|---|---|---|---|---|"]
        for i, (sec, claim, meas, ver, why) in enumerate(self.rows, 1):
            cell = lambda s: str(s).replace("|", "\\|").replace("\n", " ")  # noqa: E731
            lines.append(f"| {i} | {sec} | {cell(claim)} | {cell(meas)} | **{ver}** | {cell(why)} |")
        return "\n".join(lines)


def _over(block) -> str:
    """The words "over the last N s", N the span the block's e_rms_last_5s covers (all of a shorter run)."""
    return f"over the last {rms_window_s(block):.3g} s"


def _last_s(block) -> float | None:
    per = block.get("e_rms_per_s") or []
    return per[-1] if per else None


#: the paper's circle takes 5 s (section 6.6): the lap-to-lap comparisons below are this many seconds apart
LAP_S = 5


def _trend(block) -> float | None:
    """RMS |e| over the last second divided by the RMS over the second one lap (5 s) earlier, at the
    same phase of the circle; None for a run too short to have both (``rac reproduce --quick``)."""
    per = block.get("e_rms_per_s") or []
    if len(per) <= LAP_S or not per[-1 - LAP_S] > 0:
        return None
    return per[-1] / per[-1 - LAP_S]


def _short(block, trend) -> bool:
    """True when a claim judged on :func:`_trend` cannot be judged: a run that was short by design
    (``--quick``), not one that diverged (that one disagrees)."""
    return trend is None and "diverged" not in block


def _lap_verdict(ok: bool, block, trend) -> str:
    """AGREES/DISAGREES for a claim judged on :func:`_trend` (a diverged run disagrees); NOT_RUN for a
    run too short for it."""
    if "diverged" in block:
        return DISAGREES
    if _short(block, trend):
        return NOT_RUN
    return AGREES if ok else DISAGREES


_SHORT = f" (not judged: the run is shorter than a lap of {LAP_S} s and a second)"


def _zd_claims(c: _Claims, m: dict) -> None:
    z = m.get("zero_dynamics")
    if not z:
        c.add("6.3", "attractive equilibria A1–A3 with r1 ≈ 0.6, repelling B1, B2", "—", NOT_RUN,
              "zero dynamics not run")
        return
    by = z["by_h_center"]
    main = by[f"{z['h_center']:g}"]
    eqs = main["equilibria"]
    seq = " ".join(f"{e['label']}({e['s']:.2f})" for e in eqs)
    alternate = all(eqs[i]["stable"] != eqs[i + 1]["stable"] for i in range(len(eqs) - 1))
    c.add("6.3, Fig. 3", "along the self-motion manifold the equilibria of v_s = λN_Jᵀ∇H are attractive (A1–A3) "
          "and repelling (B1, B2) in turn",
          f"H centred at {z['h_center']:g}, s ∈ [{z['s_range'][0]:.1f}, {z['s_range'][1]:.1f}]: {seq}",
          AGREES if alternate and eqs else DISAGREES,
          "zeros of v_s alternate between dv_s/ds < 0 and > 0" if alternate else "classes do not alternate")
    for key, blk in by.items():
        att = [e for e in blk["equilibria"] if e["stable"] and e["within_joint_range"]]
        r1s = [e["q"]["r1"] for e in att]
        ok = bool(r1s) and all(abs(r - 0.6) <= 0.1 for r in r1s)
        rep_out = [e for e in blk["equilibria"] if not e["stable"] and not e["within_joint_range"]]
        c.add("6.3", "at the attractive points A1, A2, A3, r1 ≈ 0.6",
              f"H centred at {key}: r1 = " + ", ".join(f"{r:.3f}" for r in r1s) +
              (f"; {len(rep_out)} repelling points at r1 = {rep_out[0]['q']['r1']:.3f} > l1" if rep_out else ""),
              AGREES if ok else DISAGREES,
              f"criterion |r1 − 0.6| ≤ 0.1; H centred at {key} puts r1 near {key}, not 0.6" if not ok else
              "criterion |r1 − 0.6| ≤ 0.1 at every attractive point inside the joint range")
    flows = []
    ok06 = False
    for key, blk in by.items():
        f = blk["flow_from_q0"]
        flows.append(f"H {key}: ends at {f['settles_at']}, r1 = {f['q_final']['r1']:.3f}")
        if abs(float(key) - 0.6) < 1e-12:
            ok06 = abs(f["q_final"]["r1"] - 0.6) <= 0.05
    c.add("6.3", "from q(0) = (0.3, 0.7, −0.7) the joints approach and stay at the first attractive point, "
          "where r1 ≈ 0.6", "; ".join(flows) + " (eq. (51) simulated 30 s)",
          PARTLY if ok06 and len(by) > 1 else AGREES if ok06 else DISAGREES,
          "true with H centred at 0.6 (section 6.3's H); the printed H of section 6.1 (0.8) settles at r1 ≈ 0.78")
    n_all = sum(len(b["equilibria"]) for b in by.values())
    n_ok = sum(1 for b in by.values() for e in b["equilibria"] if e["simulated_stable"] == e["stable"])
    c.add("5 (Prop. 5), 6.3", "an equilibrium is attractive where dv_s/ds < 0 (and repelling where > 0)",
          f"eq. (51) simulated from ±0.02 in s beside each of {n_all} equilibria: {n_ok} agree with the sign of "
          f"dv_s/ds", AGREES if n_ok == n_all else DISAGREES,
          "runs from beside attractive points end closer, from repelling points farther")


def _run_claims(c: _Claims, m: dict) -> None:
    ex = {}
    for name, blk in m.get("experiments", {}).items():
        if "e_max" in blk:
            ex[name] = blk
        else:  # stopped before its first samples: nothing to judge
            why = blk.get("diverged", {}).get("reason") or ("interrupted" if blk.get("interrupted") else "no samples")
            c.add("—", f"run `{name}` ({blk.get('title', '')})", f"no samples: {why}", NOT_RUN,
                  "the run stopped before it recorded anything")
    ad, na, nt = ex.get("adaptive"), ex.get("nonadaptive"), ex.get("nonadaptive_true_theta")
    p5, p200 = ex.get("ns_p5"), ex.get("ns_p200")
    p5p, p200p, sgn = ex.get("ns_p5_printed"), ex.get("ns_p200_printed"), ex.get("ns_printed_sign")
    cfg = m.get("config", {})

    # section 6.4
    if na:
        rms, tr = na.get("e_rms_last_5s"), _trend(na)
        steady = rms is not None and rms > 1e-4 and "diverged" not in na and tr is not None and tr > 0.3
        c.add("6.4, Fig. 5", "non-adaptive law (θ̂ = (1,1,1,1,1), w_t = 1): a steady-state tracking error",
              f"RMS |e| {_over(na)} {_mm(rms)}, last second / the same second a lap earlier {_g(tr, '.2f')}",
              _lap_verdict(steady, na, tr),
              "the error stays of the same size lap after lap (criterion: RMS > 0.1 mm and ratio > 0.3)"
              + (_SHORT if _short(na, tr) else ""))
    else:
        c.add("6.4", "non-adaptive law: a steady-state tracking error", "—", NOT_RUN, "not run")
    if na and nt:
        ratio = nt["e_rms_last_5s"] / na["e_rms_last_5s"] if na["e_rms_last_5s"] else None
        c.add("6.4", "this steady-state error would disappear with the actual parameters",
              f"with θ̂ = θ: RMS |e| {_over(nt)} {_mm(nt['e_rms_last_5s'])} ({_g(ratio, '.1e')} of the "
              f"non-adaptive one)", AGREES if ratio is not None and ratio < 1e-2 else DISAGREES,
              "with the exact model the loop is a linear error system e → 0 (criterion: 100 times smaller)")
    # section 6.5
    for blk, name in ((p5, "λ_s = %s (reproducing)"), (p5p, "printed λ_s = %s")):
        if not blk:
            continue
        tag = name % _g(blk["gains"]["lambda_s"])
        tr = _trend(blk)
        bounded = "diverged" not in blk and blk["e_max"] < 0.1
        c.add("6.5 case 1, Fig. 6", f"Niemeyer–Slotine, P = 5I ({tag}): the tracking error remains bounded and "
              "does not converge",
              f"max |e| {_mm(blk['e_max'])}, RMS last second {_mm(_last_s(blk))}, ratio to a lap earlier "
              f"{_g(tr, '.2f')}",
              _lap_verdict(bounded and tr is not None and tr > 0.5, blk, tr) if bounded else DISAGREES,
              "criterion: no divergence, |e| < 0.1 m, and the last second's RMS error at least half the one a lap "
              "(5 s) earlier" + (_SHORT if bounded and _short(blk, tr) else ""))
        th = blk.get("theta_error_final")
        c.add("6.5 case 1, Fig. 7", f"P = 5I ({tag}): the parameters do not appear to converge",
              f"‖â − a‖ at the end {_g(th)} (‖a‖ = {THETA_NORM:.2f}), â = "
              + ", ".join(f"{v:.2f}" for v in blk["theta_hat_final"]),
              AGREES if th is not None and th > 0.3 * THETA_NORM else DISAGREES,
              "â stays far from the true values (criterion: error above 30 % of ‖a‖)")
        ours = _peak(ad) if ad else None
        pk = blk.get("tau_peak") or {}
        ok = ours is not None and _peak(blk) <= 3 * ours
        where = (f" at t = {pk['t'] * 1e3:.3g} ms (τ(0) = |K_D q̇_r(0)| = {pk['tau0']:.3g}, the same for every P; "
                 f"the {cfg_grid(pk)} output grid shows only {pk['output_grid_max']:.3g})"
                 if pk and pk["t"] > 0 else " at t = 0 (|K_D q̇_r(0)|)")
        c.add("6.5 case 1, Fig. 8", f"P = 5I ({tag}): the torques are acceptable",
              f"max |τ| {_peak(blk):.3g} N m{where} (our law: {_g(ours)} N m)", AGREES if ok else DISAGREES,
              "criterion: within 3 times our law's peak; peaks resolved by "
              + (pk.get("how", "the output grid") if pk else "the output grid") + "; the peak grows with λ_s")
        if blk.get("r1_min") is not None:
            c.add("6.5", f"(implicit) the comparison runs stay in the arm's joint range 0 ≤ r1 ≤ l1 ({tag})",
                  f"r1 from {blk['r1_min']:.3f} to {blk['r1_max']:.3f} m; {blk['joint_limit_violations']} excursions",
                  AGREES if blk["joint_limit_violations"] == 0 else DISAGREES,
                  "f = ½qᵀq pulls r1 towards 0 and through it: the prismatic link would have negative length")
    if p5 and na:
        ratio = p5["e_rms_last_5s"] / na["e_rms_last_5s"]
        c.add("6.5 case 1, 6.6", "with P = 5I the scheme behaves much like our non-adaptive scheme (similar "
              "tracking errors)", f"RMS |e| {_over(p5)}: {_mm(p5['e_rms_last_5s'])} vs non-adaptive "
              f"{_mm(na['e_rms_last_5s'])} (ratio {ratio:.2f})", AGREES if 1 / 3 <= ratio <= 3 else DISAGREES,
              "criterion: within a factor 3")
    for blk, name in ((p200, "λ_s = %s (reproducing)"), (p200p, "printed λ_s = %s")):
        if not blk:
            continue
        tag = name % _g(blk["gains"]["lambda_s"])
        tr = _trend(blk)
        slow = tr is not None and tr < 0.8 and (ad is None or _last_s(blk) > 10 * _last_s(ad))
        c.add("6.5 case 2, Fig. 9", f"P = 200I ({tag}): the tracking error appears to converge to zero, slowly",
              "RMS per second: " + ", ".join(f"{1e3 * v:.2f}" for v in blk["e_rms_per_s"]) + " mm",
              _lap_verdict(slow, blk, tr),
              "criterion: last second's RMS below 0.8 of the one a lap (5 s) earlier, yet 10 times our law's"
              + (_SHORT if _short(blk, tr) else ""))
        low = p5 if "reproducing" in name else p5p
        if low:
            closer = blk["theta_error_final"] < low["theta_error_final"]
            c.add("6.5 case 2, Fig. 10", f"P = 200I ({tag}): the parameters get closer to their actual values",
                  f"‖â − a‖ at the end {blk['theta_error_final']:.2f} vs {low['theta_error_final']:.2f} with P = 5I",
                  AGREES if closer else DISAGREES, "a smaller final parameter error than with P = 5I")
    if sgn:
        d = sgn.get("diverged")
        c.add("6.5", "ẋ_r = ẋ_d − Λ(x_d − x) as printed (erratum 8)",
              f"diverged at t = {d['t']:.3g} s: {d['reason']}" if d else f"max |e| {_mm(sgn.get('e_max'))}",
              DISAGREES if d or sgn.get("e_max", 0) > 0.1 else AGREES,
              "with the printed sign the task error obeys ė = +Λe on s = 0 and grows")
    # section 6.6
    if ad:
        fast = ad["e_final"] < 1e-5 and ad["e_rms_last_5s"] < 1e-5
        c.add("6.6, Fig. 12", "our law: the end-effector tracking errors tend to zero (fast convergence of e)",
              f"max |e| {_mm(ad['e_max'])}, |e| at the end {ad['e_final']:.2g} m, RMS {_over(ad)} "
              f"{ad['e_rms_last_5s']:.2g} m", AGREES if fast else DISAGREES, "criterion: below 0.01 mm")
        tb = cfg.get("theta_bar", 7.0)
        below = ad["theta_hat_norm_max"] < tb
        ramp = cfg.get("sigma_width", 0.0) > 0
        sig = ""
        if ad.get("sigma_active_s") is not None:
            sig = (f"; σ > 0 for {ad['sigma_active_s']:.3g} s in all, first at t = {_g(ad.get('sigma_first_t'))} s "
                   "on the output grid")
        c.add("6.6, Fig. 13", f"‖θ̂‖ never reaches its maximum value θ̄ = {tb:g}",
              f"max ‖θ̂‖ = {ad['theta_hat_norm_max']:.3f}{sig}",
              PARTLY if below and ramp else AGREES if below else DISAGREES,
              "below θ̄ only because σ's lead-in ramp acts from 0.99 θ̄ = 6.93 (σ > 0 shows it acting); with eq. "
              "(23)'s jump θ̂ reaches the sphere ‖θ̂‖ = θ̄ and slides on it, where the integrator's step collapses"
              if ramp else "the jump of eq. (23) as printed")
        c.add("6.6, Fig. 13", "the parameter estimates remain bounded",
              "θ̂ at the end = " + ", ".join(f"{v:.2f}" for v in ad["theta_hat_final"]),
              AGREES if np.isfinite(ad["theta_hat_norm_max"]) and "diverged" not in ad else DISAGREES,
              "no convergence to θ is claimed, and none is seen")
        t_near = ad.get("t_r1_near_center")
        ok = t_near is not None and t_near < 2.0 and abs(ad["r1_final"] - 0.6) < 0.05
        c.add("6.6, Fig. 11", "r1 (initially 0.3 m) converges to 0.6 almost immediately",
              f"|r1 − {cfg.get('h_r1_center', 0.6):g}| < 0.05 from t = {_g(t_near)} s (output grid); r1 at the end "
              f"{ad['r1_final']:.3f} m", AGREES if ok else DISAGREES,
              f"with H centred at {cfg.get('h_r1_center', 0.6):g} (criterion: within 0.05 of 0.6 before t = 2 s)")
        ok = ad["joint_limit_violations"] == 0 and ad["tau_max"] < 1e3
        c.add("6.6, Figs. 11, 14", "the joint positions remain bounded (and the torques with them)",
              f"r1 in [{ad['r1_min']:.3f}, {ad['r1_max']:.3f}] m, {ad['joint_limit_violations']} joint-range "
              f"excursions, max |τ| {ad['tau_max']:.3g} N m", AGREES if ok else DISAGREES,
              "inside the joint range all along; the torque peak is at t = 0 where v(0) is large")
        rng_q = ad.get("q_range_after_2s_paper")
        if rng_q:
            ok = rng_q[0] < 0.05 and min(rng_q[1:]) > 0.3
            c.add("6.6", "a control input holds the prismatic joint r1 while the revolute joints trace the circle",
                  f"ranges after t = 2 s: r1 {rng_q[0]:.3f} m, φ1 {rng_q[1]:.2f} rad, φ2 {rng_q[2]:.2f} rad",
                  AGREES if ok else DISAGREES,
                  "criterion: r1 varies by less than 5 cm, each angle by more than 0.3 rad")
        z = m.get("zero_dynamics")
        if z:
            att = [e for e in z["equilibria"] if e["stable"]]
            qf = np.asarray(ad["q_final_paper"])
            near = min(att, key=lambda e: float(np.linalg.norm(np.array(list(e["q"].values())) - qf))) if att else None
            if near:
                c.add("6.6", "r1 ≈ 0.6 is the stable equilibrium of the zero dynamics, verified by the simulation",
                      f"closed loop ends at q = ({', '.join(f'{v:.3f}' for v in qf)}); nearest attractive point "
                      f"{near['label']} at r1 = {near['q']['r1']:.3f}",
                      AGREES if abs(near["q"]["r1"] - ad["r1_final"]) < 0.05
                      else DISAGREES, "the closed loop moves r1 as the circle is traced, around that equilibrium")
        V_ok = ad["lyapunov_increase_max"] <= 1e-7 * max(ad["lyapunov_initial"], 1e-12)
        c.add("Theorem 1", "V = ½ρᵀDρ + ½θ̃ᵀΓθ̃ never increases along our law",
              f"V {ad['lyapunov_initial']:.3g} → {ad['lyapunov_final']:.3g}, largest step increase "
              f"{ad['lyapunov_increase_max']:.2g}", AGREES if V_ok else DISAGREES, "V̇ = −ρᵀK_rρ − σθ̃ᵀθ̂ ≤ 0")
    ns = ex.get("adaptive_no_sigma")
    if ns:
        ok = "diverged" not in ns and ns["e_rms_last_5s"] < 1e-5
        c.add("6.6", "the controller works well without the σ term",
              f"σ0 = 0: RMS |e| {_over(ns)} {ns['e_rms_last_5s']:.2g} m, max ‖θ̂‖ "
              f"{ns['theta_hat_norm_max']:.3g}, θ̂ at the end = "
              + ", ".join(f"{v:.2f}" for v in ns["theta_hat_final"]),
              AGREES if ok else DISAGREES,
              "the error converges as with σ (criterion: below 0.01 mm); ‖θ̂‖ then exceeds θ̄ during the transient")
    # comparison
    if ad and p5:
        ratio = p5["e_rms_last_5s"] / max(ad["e_rms_last_5s"], 1e-300)
        c.add("6.6", "with Γ⁻¹ = 5I (P = 5I for theirs) our law converges fast where Niemeyer–Slotine's stays "
              "bounded; much larger gains are needed for theirs to converge",
              f"RMS |e| {_over(ad)}: ours {ad['e_rms_last_5s']:.2g} m, theirs P = 5I "
              f"{p5['e_rms_last_5s']:.2g} m ({ratio:.2g} times), P = 200I "
              f"{(p200 or {}).get('e_rms_last_5s', float('nan')):.2g} m", AGREES if ratio > 10 else DISAGREES,
              "criterion: theirs at least 10 times ours, even with P = 200I")
    if ad and p5 and p200:
        a, b, cc = ad["e_rms_last_5s"], p200["e_rms_last_5s"], p5["e_rms_last_5s"]
        c.add("6.5, 6.6", "tracking error ordering: ours < Niemeyer–Slotine P = 200I < P = 5I",
              f"{a:.2g} < {b:.2g} < {cc:.2g} m (RMS {_over(ad)})", AGREES if a < b < cc else DISAGREES,
              "as Figs. 6, 9 and 12 show")


#: the errata: (title, what the paper prints, what is right, the check). Their order gives the numbers that the
#: code's "ERRATA item N" references use (report.md, "Errata").
ERRATA = [
    ("Joint order", "Section 6.1 writes q = (r1, φ1, φ2), but the chain (Fig. 2, x = r1(C1, S1) + r2(C12, S12)) "
     "is φ1 at the base, then the prismatic r1, then φ2.",
     "rac keeps the URDF order (φ1, r1, φ2) and converts only when comparing with the paper "
     "(`rac.robot.rpr.to_paper`); every q in this report and in metrics.json is in the paper's order.",
     "`tests/test_robot.py::test_rpr_structure`, `test_forward_kinematics_matches_yourdfpy`"),
    ("Inertia matrix D (section 6.1)", "The entries printed with S12 and C12 must read sin φ2 and cos φ2 "
     "(the relative angle).", "With that change D equals Pinocchio's CRBA on urdf/rpr.urdf to machine "
     "precision; with S12/C12 it does not.",
     "`tests/test_robot.py::test_crba_equals_paper_inertia`, `test_printed_inertia_with_s12_c12_is_wrong`"),
    ("θ3 (section 6.1)", "θ3 is printed (m_c/3 + mL) r2²; it is (m2/3 + mL) r2².",
     "θ = (5.8, 3.09, 1.836, 0.5, 0.1667) follows from Table 1 when link 1 is a uniform rod of mass m1, "
     "length l1, tip at r1; link 2 a uniform rod; the load a point mass at the tip; the base link massless; "
     "gravity normal to the plane.", "`tests/test_robot.py::test_theta_from_table1`, "
     "`test_gravity_is_normal_to_plane`"),
    ("Coriolis matrix and regressor, eq. (55)", "The printed C and Y are partly garbled (Y's first entry, "
     "and a C for which Ḋ − 2C is not skew-symmetric).", "rac re-derives Y from D with the Christoffel C, "
     "so that Yθ = D a + C v.", "`tests/test_regressor.py::test_rpr_closed_form_equals_pinocchio`, "
     "`test_mdot_minus_2c_is_skew`"),
    ("Section 3.1, Theorem 1, Lemma 6", "C is n×n (printed m×n). The Lyapunov function is "
     "V = ½ρᵀDρ + ½θ̃ᵀΓθ̃ with V̇ = −ρᵀK_rρ − σθ̃ᵀθ̂. In Lemma 6, N_Jᵀ N_J = I_r (printed I_n). "
     "In section 6.6, w_i means w_t.", "V̇ computed from its definition along the closed loop equals the "
     "bound at random states; V never increases in the run.",
     "`tests/test_controller.py::test_lyapunov_derivative_matches_theorem1`; claims table, Theorem 1 row"),
    ("The objective H (sections 6.1 and 6.3)", "Section 6.1 prints H = ½[100(r1 − 0.8)² + φ1² + φ2²]; "
     "section 6.3's zero dynamics and the text (r1 ≈ 0.6, twice) use (r1 − 0.6).",
     "Only the centre 0.6 reproduces the described behaviour: with 0.8 the attractive equilibria and the "
     "closed loop put r1 near 0.78.", "claims table, zero-dynamics rows (both centres)"),
    ("Values the paper does not give", "γ of eq. (9) for the simulations, Λ of the comparison scheme, the "
     "circle's centre and direction (only \"radius 0.2 m through (0.83, 0.19), 5 s\").",
     "rac uses γ = 10 1/s, Λ = γ I, the circle starting at (0.83, 0.19) at t = 0 with centre (0.63, 0.19), "
     "counter-clockwise; K(q0) = (0.8294, 0.1933), so e(0) = 3.3 mm. All are settings in metrics.json.",
     "metrics.json `config`"),
    ("Niemeyer–Slotine's scheme (section 6.5)", "ẋ_r = ẋ_d − Λ(x_d − x) has the error's sign flipped "
     "(the usual form is ẋ_d − Λ(x − x_d)); the regressor is printed n×n and â ∈ Rⁿ, but it is 3×5 and "
     "â ∈ R⁵; Y(q, q̇, q̈, q̈_r) reads Y(q, q̇, q̇_r, q̈_r); K_D = 50 I5 is a 3×3 gain, 50 I3; "
     "Figs. 6–10 cite reference [18] but mean [19].",
     "With the printed sign the error grows (ė = +Λe on the sliding surface); the printed gains give the "
     "described error and parameter behaviour but initial torques of kN m, not the \"acceptable\" ones of "
     "Fig. 8; λ_s = 5 gives both (both runs are in metrics.json).",
     "`tests/test_niemeyer_slotine.py`; claims table, section 6.5 rows and the printed-sign row"),
    ("Joint range (Table 1)", "l1 = 1.0 m is the maximum length of the radial link; no lower limit is given, "
     "but r1 < 0 is not physical.", "Niemeyer–Slotine's f = ½qᵀq pulls r1 through 0 in every comparison run; "
     "the self-motion manifold reaches r1 = 1.45 > l1, where the repelling equilibria lie. Runs report their "
     "joint-range excursions.", "claims table, joint-range rows; metrics `r1_min`, `joint_limit_violations`"),
    ("σ of eq. (23) and ‖θ̂‖ < 7 (section 6.6)", "The text says ‖θ̂‖ never reaches θ̄ = 7.",
     "With eq. (23)'s jump as printed ‖θ̂‖ reaches 7 within the first 0.03 s and slides on the sphere ‖θ̂‖ = θ̄ "
     "(the integrator's step collapses); rac's default lets σ rise from 0.99 θ̄, which keeps ‖θ̂‖ below 7 and "
     "Theorem 1's bound (0.99 θ̄ = 6.93 > ‖θ‖ = 6.84).", "`tests/test_controller.py::test_sigma_ramp`; "
     "claims table, ‖θ̂‖ row; `rac reproduce --only adaptive --sigma-width 0` stops at t ≈ 0.015 s within "
     "seconds: \"the LSODA integrator's step has collapsed\" (rac's stall guard)"),
    ("Section 6.3's labels", "\"The motion of the joints will approach and stay at the point A1 (as A2 is "
     "the first attractive equilibrium point)\" names two different points for one.",
     "The flow from q(0) ends at the first attractive point in the direction of v_s(q0); this report labels "
     "equilibria A1, A2, … and B1, B2, … in order of increasing s.", "claims table, zero-dynamics rows"),
]


def _lambda_s_note(metrics: dict) -> str:
    ex = metrics.get("experiments", {})
    a, b = ex.get("ns_p5"), ex.get("ns_p5_printed")
    if not (a and b):
        return "* Niemeyer–Slotine: only the printed gains were run."
    a2, b2 = ex.get("ns_p200", {}), ex.get("ns_p200_printed", {})
    return (f"* Why λ_s = {a['gains']['lambda_s']:g} besides the printed {b['gains']['lambda_s']:g}: with the printed "
            f"value the error and parameter claims hold (rows below) but the torque peaks at "
            f"{_peak(b):.3g} N m{_at(b)} with P = 5I and {_peak(b2):.3g} N m{_at(b2)} with P = 200I "
            f"(τ(0) = |K_D q̇_r(0)| = {(b.get('tau_peak') or {}).get('tau0', float('nan')):.3g} N m, q̇(0) = 0, does not "
            f"depend on P; peaks resolved by {(b.get('tau_peak') or {}).get('how', 'the output grid')}), not the "
            f"\"acceptable\" torques of Fig. 8; with λ_s = "
            f"{a['gains']['lambda_s']:g} they are {_peak(a):.3g} and {_peak(a2):.3g} N m and "
            f"every other claim still holds. Figs. 6–10 show the λ_s = {a['gains']['lambda_s']:g} runs; both are in "
            f"metrics.json (`ns_p5`, `ns_p200`, `ns_p5_printed`, `ns_p200_printed`).")


def _peak(blk: dict) -> float:
    """The run's torque peak, resolved (``tau_peak``) where the block has it, else the output grid's."""
    if not blk:
        return float("nan")
    pk = blk.get("tau_peak")
    return pk["value"] if pk else blk.get("tau_max", float("nan"))


def _at(blk: dict) -> str:
    pk = (blk or {}).get("tau_peak")
    return f" at t = {pk['t'] * 1e3:.2g} ms" if pk else ""


def cfg_grid(pk: dict) -> str:
    """'1 ms' from the peak's ``how``."""
    how = pk.get("how", "")
    return how.split("and the ")[-1].split(" output grid")[0] if "and the " in how else "output"


def write_report(metrics: dict, path: str | Path, figure_prefix: str = "") -> Path:
    """Write report.md for a metrics dict; figures are linked as ``figure_prefix + name``. Returns the path."""
    path = Path(path)
    c = _Claims()
    _zd_claims(c, metrics)
    _run_claims(c, metrics)
    cfg = metrics.get("config", {})
    lines = ["# Reproduction of section 6 of Luo, Ahmad & Zribi (1992)", ""]
    if metrics.get("quick"):
        lines += [f"**Quick run** (`--quick`: every run {cfg.get('duration')} s): the verdicts about convergence "
                  "and steady state need the full 10 s runs and are not meaningful here.", ""]
    lines += [
        "Produced by `rac reproduce --out DIR` (this page: `python -m rac.experiments.report DIR docs/`); "
        "every number comes from `metrics.json` of the same run "
        f"(format `{metrics.get('format')}`). q = (r1, φ1, φ2) in the paper's order; SI units.",
        "",
        "## Settings", "",
        f"* our law (section 6.6): K_r = {cfg.get('K_r')} I, Γ⁻¹ = {cfg.get('Gamma_inv')} I, γ = {cfg.get('gamma')} "
        f"1/s, λ = {cfg.get('lam')}, θ̄ = {cfg.get('theta_bar')}, σ0 = {cfg.get('sigma0')}, σ ramp width "
        f"{cfg.get('sigma_width')}, H centred at r1 = {cfg.get('h_r1_center')}, {cfg.get('duration')} s.",
        f"* non-adaptive (section 6.4): θ̂ = {tuple(cfg.get('nonadaptive_theta_hat', ()))}, adaptation off, w_t = 1.",
        f"* Niemeyer–Slotine (section 6.5): K_D = {cfg.get('ns_K_D')} I, P = {cfg.get('ns_P_low')} I and "
        f"{cfg.get('ns_P_high')} I, λ_s = {cfg.get('ns_lambda_s')} (the printed {cfg.get('ns_lambda_s_printed')} "
        f"is run too), Λ = {cfg.get('ns_Lambda') or cfg.get('gamma')} I (not given), ẋ_r sign "
        f"\"{cfg.get('ns_error_sign')}\", f = ½qᵀq, â(0) = 0; "
        f"integrated with {cfg.get('ns_method') or cfg.get('method')} "
        f"(our law's runs: {cfg.get('method')}).",
        _lambda_s_note(metrics),
        f"* zero dynamics (sections 5, 6.3): manifold traced over s ∈ [−{cfg.get('zd_s_span')}, "
        f"{cfg.get('zd_s_span')}] in steps of {cfg.get('zd_ds')}, λ = {cfg.get('lam')}, H centres "
        f"{tuple(cfg.get('zd_h_centers', ()))}.",
        "",
        "## Claims", "",
        c.table(), "",
    ]
    z = metrics.get("zero_dynamics")
    if z:
        lines += ["## Equilibria of the zero dynamics", "",
                  "| H centre | label | s | r1 (m) | φ1 (rad) | φ2 (rad) | dv_s/ds | class | eq. (51) from beside it | "
                  "in joint range |", "|---|---|---|---|---|---|---|---|---|---|"]
        for key, blk in z["by_h_center"].items():
            for e in blk["equilibria"]:
                q = e["q"]
                sim = {True: "attractive", False: "repelling", None: "mixed"}[e["simulated_stable"]]
                lines.append(f"| {key} | {e['label']} | {e['s']:.3f} | {q['r1']:.4f} | {q['phi1']:.4f} | "
                             f"{q['phi2']:.4f} | {e['dv_s_ds']:.3g} | {'attractive' if e['stable'] else 'repelling'} "
                             f"| {sim} | {'yes' if e['within_joint_range'] else 'no'} |")
        lines += ["", f"The traced path stays on K(q) = x0 to {z['residual_max']:.1e} m."]
        lines.append("")
    figs = metrics.get("figures", {})
    lines += ["## Figures", ""]
    if "files" in figs:
        for f in figs["files"]:
            lines.append(f"![{f}]({figure_prefix}{f})")
        lines.append("")
    else:
        lines += [f"Figures skipped: {figs.get('skipped', 'not requested')}.", ""]
    lines += ["## Errata", "",
              "What the paper prints that is wrong, contradictory or missing, and the check that shows it.", ""]
    for i, (title, printed, right, check) in enumerate(ERRATA, 1):
        lines += [f"{i}. **{title}.** {printed} {right} *Check:* {check}.", ""]
    from ..io import atomic_write_text

    atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def publish(run_dir: str | Path, docs_dir: str | Path) -> Path:
    """Copy a run's report and figures into the repository's docs: ``docs/reproduction.md`` + ``docs/figures/``.

    Regenerate the committed report with::

        rac reproduce --out out/ && python -m rac.experiments.report out/ docs/
    """
    import json
    import shutil

    run_dir, docs_dir = Path(run_dir), Path(docs_dir)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    fig_dir = docs_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    for name in metrics.get("figures", {}).get("files", []):
        shutil.copyfile(run_dir / name, fig_dir / name)
    return write_report(metrics, docs_dir / "reproduction.md", figure_prefix="figures/")


if __name__ == "__main__":  # pragma: no cover
    import sys

    if len(sys.argv) != 3:
        sys.exit("usage: python -m rac.experiments.report RUN_DIR DOCS_DIR")
    print(publish(sys.argv[1], sys.argv[2]))
