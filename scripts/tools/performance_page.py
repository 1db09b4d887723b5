"""Regenerate the end-to-end section of docs/performance.md from one measuring run.

Runs ``rac bench``'s end-to-end table (:func:`rac.experiments.loop_bench.e2e_table`: the Panda
1 kHz 10 s run on each plant with each backend, the driver overhead, the start-up times) and the
MuJoCo integrator/sub-step table (scripts/tools/mujoco_substeps.py), and writes them between the
page's ``<!-- e2e:begin -->`` and ``<!-- e2e:end -->`` markers, with the machine and its load.

    python scripts/tools/performance_page.py [--dry-run]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "performance.md"
BEGIN, END = "<!-- e2e:begin -->", "<!-- e2e:end -->"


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
           f"start, {load1:.1f} at the end: the machine was shared, so the figures are slower than an idle "
           "machine's, and ratios within the table are the comparable part; one Panda `rnea` took "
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dry-run", action="store_true", help="print the section, leave the page alone")
    a = ap.parse_args(argv)
    body = section()
    if a.dry_run:
        print(body)
        return 0
    page = PAGE.read_text(encoding="utf-8")
    head, rest = page.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    PAGE.write_text(f"{head}{BEGIN}\n{body}\n{END}{tail}", encoding="utf-8")
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
