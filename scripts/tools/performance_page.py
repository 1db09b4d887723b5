"""Regenerate the measured sections of docs/performance.md from one measuring run.

Runs ``rac bench``'s end-to-end table (:func:`rac.experiments.loop_bench.e2e_table`: the Panda
1 kHz 10 s run on each plant with each backend, the driver overhead, the start-up times) and the
MuJoCo integrator/sub-step table (scripts/tools/mujoco_substeps.py), and writes them between the
page's ``<!-- e2e:begin -->`` and ``<!-- e2e:end -->`` markers, with the machine and its load; then
``rac bench --joints`` (:func:`rac.experiments.bench_joints.run`, n = 4 … 30) between
``<!-- joints:begin -->`` and ``<!-- joints:end -->`` (``--no-joints`` leaves that section alone).

    python scripts/tools/performance_page.py [--dry-run] [--no-joints]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "performance.md"
BEGIN, END = "<!-- e2e:begin -->", "<!-- e2e:end -->"
JOINTS_BEGIN, JOINTS_END = "<!-- joints:begin -->", "<!-- joints:end -->"


def section() -> str:
    sys.path.insert(0, str(Path(__file__).parent))
    import mujoco_substeps

    from rac.controllers.adaptive import native_available
    from rac.experiments.bench import machine
    from rac.experiments.loop_bench import e2e_table

    load0 = os.getloadavg()[0]
    backends = ["native", "python"] if native_available() else ["python"]
    fig = e2e_table(backends)
    rows = mujoco_substeps.measure()
    load1 = os.getloadavg()[0]
    out = [f"Measured by `scripts/tools/performance_page.py` on {machine()} (load average {load0:.1f} at the "
           f"start, {load1:.1f} at the end; the machine is shared, so ratios within the table are the "
           "comparable part, and any figure can be slower than an idle machine's; one Panda `rnea` took "
           f"{fig['rnea_us']:.2f} µs during the run, 1.11 µs on the idle machine).", "",
           "| plant | step | wall of 10 s simulated | real-time factor |", "|---|---|---|---|"]
    for r in fig["runs"]:
        out.append(f"| {r['plant']} | {r['backend_used']} | {r['wall_s']:.2f} s | {r['real_time_factor']:.1f} |")
    o, s = fig["driver_overhead"], fig["startup"]
    out += ["", f"The driver's own cost (a null controller against a null plant, "
                f"`rac.experiments.loop_bench.driver_overhead_us`): {o['per_sample_us']:.1f} µs per sample. "
                f"Start-up: `import rac` {s['import_rac_ms']:.0f} ms, "
                f"`from rac import AdaptiveController, PinocchioPlant, simulate_sampled, load_robot` "
                f"{s['import_common_ms']:.0f} ms (`python -X importtime`, the imports alone), `rac --help` "
                f"{s['rac_help_ms']:.0f} ms wall against {s['python_ms']:.0f} ms for `python -c pass`.", "",
            "MuJoCo's integrators and sub-steps on the same run (native step), against a fine-step reference "
            "(RK4, 100 sub-steps per period, h = 10 µs):", "", mujoco_substeps.markdown(rows)]
    return "\n".join(out)


def _us(v: float) -> str:
    """µs with the digits the timings carry: 2.40, 29.0, 124."""
    return f"{v:.2f}" if v < 10 else f"{v:.1f}" if v < 100 else f"{v:.0f}"


def joints_section() -> str:
    """The step on serial chains of n = 4 … 30 joints (``rac bench --joints``) as the page's table, with the
    load and what the figures say (the fixed sizes' gain, the dynamic path's cost per joint)."""
    import numpy as np

    from rac.experiments import bench_joints

    load0 = os.getloadavg()[0]
    figs = bench_joints.run(bench_joints.JOINTS)
    load1 = os.getloadavg()[0]

    def cell(f, key):
        v = f[key]
        return "n/a" if v is None else f"{_us(v)} µs ({v / f['rnea_us']:.1f}×)"

    rows = ["| n | one `rnea` | `step`, Python | `step`, native, fixed sizes | `step`, native, dynamic sizes |",
            "|---|---|---|---|---|"]
    for n, f in figs.items():
        rows.append(f"| {n} | {f['rnea_us']:.2f} µs | {cell(f, 'step_python_us')} | {cell(f, 'step_native_us')} | "
                    f"{cell(f, 'step_native_dynamic_us')} |")
    both = [f for f in figs.values() if f["step_native_us"] and f["step_native_dynamic_us"]]
    dyn = [(n, f["step_native_dynamic_us"]) for n, f in figs.items() if f["step_native_dynamic_us"]]
    notes = []
    if both:
        gain = np.median([1 - f["step_native_us"] / f["step_native_dynamic_us"] for f in both])
        notes.append(f"the fixed sizes gain {100 * gain:.0f} % over the dynamic ones (median over the n they share)")
    if len(dyn) > 1:
        slope = np.polyfit([n for n, _ in dyn], [v for _, v in dyn], 1)[0]
        notes.append(f"the dynamic-size path costs about {slope:.2f} µs per joint (least squares over "
                     f"n = {dyn[0][0]} … {dyn[-1][0]})")
    ratios = [f["step_native_dynamic_us"] / f["rnea_us"] for f in figs.values() if f["step_native_dynamic_us"]]
    if ratios:
        notes.append(f"the native step stays at {min(ratios):.1f}–{max(ratios):.1f}× one `rnea` call for every n")
    return "\n".join([
        f"Measured by `scripts/tools/performance_page.py` (load average {load0:.1f} at the start, {load1:.1f} at "
        "the end; best of 3 rounds, every n once per round; ×: multiples of that n's `rnea` call):", "", *rows, "",
        "On this machine " + "; ".join(notes) + "." if notes else ""])


def _replace(page: str, begin: str, end: str, body: str) -> str:
    head, rest = page.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dry-run", action="store_true", help="print the sections, leave the page alone")
    ap.add_argument("--no-joints", action="store_true", help="leave the n-joints section alone")
    a = ap.parse_args(argv)
    body = section()
    joints = None if a.no_joints else joints_section()
    if a.dry_run:
        print(body, joints or "", sep="\n\n")
        return 0
    page = _replace(PAGE.read_text(encoding="utf-8"), BEGIN, END, body)
    if joints is not None:
        page = _replace(page, JOINTS_BEGIN, JOINTS_END, joints)
    PAGE.write_text(page, encoding="utf-8")
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
