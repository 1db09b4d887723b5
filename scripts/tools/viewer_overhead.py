"""Cost of streaming the paper's run (rac.experiments.paper.run_adaptive) to a live viewer.

    python scripts/tools/viewer_overhead.py [--repeat 5] [--browser] [--fps 30]

Runs the paper's 10 s run alternately without and with a LivePublisher (and, with
``--browser``, with a headless Chromium connected to the page). Prints, as medians:
the wall and CPU time of the run, and the time spent inside the publisher (wall and
CPU of the simulating thread) relative to the run without viewer. On a shared,
loaded machine wall times are noisy; the publisher's CPU time is what streaming
costs the simulation itself. Used for the figures in docs/viewer.md.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from rac.experiments.paper import PaperConfig, run_adaptive
from rac.robot.rpr import from_paper
from rac.viz import LivePublisher, MeshcatViewer, path_points


def timed(on_sample=None) -> tuple[float, float]:
    """(wall time, CPU time of this process) of one paper run, s."""
    t0, c0 = time.perf_counter(), time.process_time()
    run_adaptive(PaperConfig(), on_sample=on_sample)
    if on_sample is not None:
        on_sample.flush()
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--browser", action="store_true", help="also with a headless Chromium connected")
    ap.add_argument("--fps", type=float, default=30.0, help="the publisher's frame rate (default 30)")
    a = ap.parse_args()
    cfg = PaperConfig()
    cases = ["no viewer", "viewer, no browser"] + (["viewer + headless Chromium"] if a.browser else [])
    rows: dict = {c: [] for c in cases}
    with MeshcatViewer("rpr") as v:
        q0 = from_paper(np.asarray(cfg.q0_paper))
        path = path_points(cfg.circle(), 0.0, cfg.duration)
        v.frame_camera([q0], v.to_world(path))
        v.set_path(path)
        for _ in range(a.repeat):
            for case in cases:
                if case == "no viewer":
                    rows[case].append(timed() + (0.0, 0.0, 0))
                    continue
                browser = None
                if case.endswith("Chromium"):  # connected for this run only (it renders on our cores)
                    from rac.viz.screenshot import HeadlessBrowser
                    from rac.viz.server import wait_for_browser

                    browser = HeadlessBrowser(v.url, size=(640, 480))
                    if not wait_for_browser(v.server, 60):
                        raise SystemExit("the headless browser did not connect")
                    time.sleep(2.0)  # let it finish loading the page
                pub = LivePublisher(v, fps=a.fps, trajectory=cfg.circle(), t_end=cfg.duration)
                rows[case].append(timed(pub) + (pub.busy, pub.busy_cpu, pub.frames))
                if browser is not None:
                    browser.close()
                v.clear_trace()
    med = {c: [statistics.median(x) for x in zip(*rows[c])] for c in cases}
    w0, c0 = med["no viewer"][:2]
    print(f"paper run, {a.fps:g} fps, median of {a.repeat}; "
          "run CPU = this process (the server and the browser are other processes)")
    for c in cases:
        w, cpu, busy, busy_cpu, frames = med[c]
        line = (f"{c:28s} run wall {w:6.2f} s ({100 * (w / w0 - 1):+5.1f} %)  "
                f"run CPU {cpu:6.2f} s ({100 * (cpu / c0 - 1):+5.1f} %)")
        if c != "no viewer":
            line += (f"  in publisher: wall {busy:5.3f} s ({100 * busy / w0:4.1f} %), "
                     f"CPU {busy_cpu:5.3f} s ({100 * busy_cpu / c0:4.1f} %), {frames:.0f} frames")
        print(line)


if __name__ == "__main__":
    main()
