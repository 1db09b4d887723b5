"""A sweep's ``summary.md`` and plots, from its rows (:mod:`.sweep`).

Plots (PNG, matplotlib): for each grid key, the median RMS error against its values with a
10-90 % band over the other dimensions (``vs_<key>.png``); for two grids, a heat map of the
median (``heatmap.png``); for random keys, each draw's RMS error against the drawn value
(``vs_<key>.png``; a ``Ball`` key against the norm of its draw) and the empirical CDFs of the
RMS error and the final relative parameter error, one curve per grid combination (``ecdf.png``).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from ..io import atomic_write_text, atomic_writer

METRIC = "e_rms"
THETA = "theta_rel_error_final"


def _fname(key: str) -> str:
    return key.replace(".", "_")


def _finite(rows, col=METRIC):
    return np.array([r[col] for r in rows if r["status"] == "ok" and math.isfinite(r[col])], dtype=float)


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _quantiles(x: np.ndarray) -> str:
    if x.size == 0:
        return "– | – | –"
    p10, p50, p90 = np.percentile(x, [10, 50, 90])
    return f"{p10:.3e} | {p50:.3e} | {p90:.3e}"


def write_report(rows: list[dict], sweep, out: Path, run=None, base_text: str | None = None) -> list[str]:
    """Write ``out/summary.md`` and the plots; returns the file names written."""
    written = ["summary.md"]
    grid_keys = [k for k, _ in sweep.grids]
    rand_keys = [r.key for r in sweep.randoms]
    lines = ["# Sweep summary", ""]
    counts = {s: sum(r["status"] == s for r in rows) for s in ("ok", "diverged", "refused", "error")}
    lines.append(f"{len(rows)} points: " + ", ".join(f"{n} {s}" for s, n in counts.items()) + ".")
    lines.append("")
    if grid_keys:
        lines.append("Grids: " + "; ".join(f"`{k}` = {', '.join(_fmt(v) for v in vals)}" for k, vals in sweep.grids)
                     + ".")
    if rand_keys:
        lines.append(f"Random: {sweep.n_random} draws of " + ", ".join(f"`{r.key}` ~ {r.spec()}"
                                                                     for r in sweep.randoms)
                     + f" (seed {sweep.seed}).")
    lines.append("")
    if run is not None:
        ran = [r for r in rows if math.isfinite(r.get("point_time_s", math.nan))]
        over = [r["point_time_s"] - r["wall_time_s"] for r in ran if math.isfinite(r["wall_time_s"])]
        lines.append(f"This invocation ran {run.ran} points ({run.skipped} finished before) on {run.scheduler} "
                     f"with {run.workers} workers in {run.wall_s:.1f} s"
                     + (f"; mean set-up overhead per point {np.mean(over):.3f} s (point time - run time)"
                        if over else "") + ".")
        lines.append("")
    lines += [f"## {METRIC} (RMS tracking error, m) and {THETA} (|theta_hat - theta| / |theta| at the end) "
              "of the ok points", "",
              f"| {' | '.join(grid_keys) or 'all'} | n ok | {METRIC} p10 | p50 | p90 | theta rel err p10 | p50 | p90 |",
              "|" + "---|" * (max(len(grid_keys), 1) + 7)]
    combos = list(itertools.product(*[vals for _, vals in sweep.grids])) if grid_keys else [()]
    for combo in combos:
        sel = [r for r in rows if all(r[k] == v for k, v in zip(grid_keys, combo))]
        lab = " | ".join(_fmt(v) for v in combo) or "all"
        lines.append(f"| {lab} | {len(_finite(sel))} | {_quantiles(_finite(sel))} | "
                     f"{_quantiles(_finite(sel, THETA))} |")
    errs = [r for r in rows if r["status"] != "ok"]
    if errs:
        lines += ["", "## Points that did not finish", "", "| index | status | error |", "|---|---|---|"]
        for r in errs[:50]:
            lines.append(f"| {r['index']} | {r['status']} | {r['error'].replace('|', '/')[:200]} |")
    try:
        plots = _plots(rows, sweep, out)
    except ImportError:
        plots = []
        lines += ["", "(no plots: matplotlib is not installed; `pip install rac[sweep]`)"]
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    written += plots
    atomic_write_text(out / "summary.md", "\n".join(lines) + "\n")
    return written


def _save(fig, path: Path) -> None:
    with atomic_writer(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110)


def _plots(rows, sweep, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return names
    for key, vals in sweep.grids:
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
        xs = list(range(len(vals))) if not numeric else [float(v) for v in vals]
        med, lo, hi = [], [], []
        for v in vals:
            x = _finite([r for r in ok if r[key] == v])
            q = np.percentile(x, [10, 50, 90]) if x.size else [np.nan] * 3
            lo.append(q[0])
            med.append(q[1])
            hi.append(q[2])
        fig, ax = plt.subplots(figsize=(5, 3.4))
        ax.fill_between(xs, lo, hi, alpha=0.3, label="10-90 %")
        ax.plot(xs, med, "o-", label="median")
        if not numeric:
            ax.set_xticks(xs, [str(v) for v in vals])
        ax.set_xlabel(key)
        ax.set_ylabel(f"{METRIC} (m)")
        ax.set_yscale("log")
        ax.legend()
        fig.tight_layout()
        name = f"vs_{_fname(key)}.png"
        _save(fig, out / name)
        plt.close(fig)
        names.append(name)
    if len(sweep.grids) == 2:
        (k1, v1), (k2, v2) = sweep.grids
        Z = np.full((len(v2), len(v1)), np.nan)
        for i, a in enumerate(v1):
            for j, b in enumerate(v2):
                x = _finite([r for r in ok if r[k1] == a and r[k2] == b])
                if x.size:
                    Z[j, i] = np.median(x)
        fig, ax = plt.subplots(figsize=(5, 3.8))
        im = ax.imshow(np.log10(Z), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(v1)), [_fmt(v) for v in v1])
        ax.set_yticks(range(len(v2)), [_fmt(v) for v in v2])
        ax.set_xlabel(k1)
        ax.set_ylabel(k2)
        fig.colorbar(im, ax=ax, label=f"log10 median {METRIC} (m)")
        fig.tight_layout()
        _save(fig, out / "heatmap.png")
        plt.close(fig)
        names.append("heatmap.png")
    if sweep.randoms:
        for r in sweep.randoms:
            fig, ax = plt.subplots(figsize=(5, 3.4))
            if r.dist == "Ball":  # three numbers "x,y,z": against their norm
                xs = [float(np.linalg.norm([float(v) for v in str(row[r.key]).split(",")])) for row in ok]
                ax.set_xlabel(f"|{r.key}|")
            else:
                xs = [row[r.key] for row in ok]
                ax.set_xlabel(r.key)
            ax.plot(xs, [row[METRIC] for row in ok], ".", alpha=0.7)
            ax.set_ylabel(f"{METRIC} (m)")
            ax.set_yscale("log")
            fig.tight_layout()
            name = f"vs_{_fname(r.key)}.png"
            _save(fig, out / name)
            plt.close(fig)
            names.append(name)
        grid_keys = [k for k, _ in sweep.grids]
        combos = list(itertools.product(*[vals for _, vals in sweep.grids])) if grid_keys else [()]
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
        for combo in combos[:8]:
            sel = [row for row in ok if all(row[k] == v for k, v in zip(grid_keys, combo))]
            lab = ", ".join(f"{k}={_fmt(v)}" for k, v in zip(grid_keys, combo)) or "all"
            for ax, col in zip(axes, (METRIC, THETA)):
                x = np.sort(_finite(sel, col))
                if x.size:
                    ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=lab)
        axes[0].set_xlabel(f"{METRIC} (m)")
        axes[1].set_xlabel("|theta_hat(T) - theta| / |theta|")
        for ax in axes:
            ax.set_xscale("log")
            ax.set_ylabel("fraction of draws")
        axes[0].legend(fontsize=7)
        fig.tight_layout()
        _save(fig, out / "ecdf.png")
        plt.close(fig)
        names.append("ecdf.png")
    return names
