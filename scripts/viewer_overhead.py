"""Wall time of the paper's run (rac.experiments.paper.run_adaptive) with and without a live viewer.

    python scripts/viewer_overhead.py [--repeat 3] [--browser]

Prints the best-of-``repeat`` wall and CPU time without a viewer, with a viewer streaming
(no browser), and with a headless Chromium connected (``--browser``), and the
relative overheads. Used for the figures in README, "Viewer".
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from rac.experiments.paper import PaperConfig, run_adaptive
from rac.rpr import from_paper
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
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--browser", action="store_true", help="also with a headless Chromium connected")
    a = ap.parse_args()
    cfg = PaperConfig()
    rows = {"no viewer": [], "viewer, no browser": []}
    if a.browser:
        rows["viewer + headless Chromium"] = []
    with MeshcatViewer("rpr") as v:
        q0 = from_paper(np.asarray(cfg.q0_paper))
        path = path_points(cfg.circle(), 0.0, cfg.duration)
        v.frame_camera([q0], v.to_world(path))
        v.set_path(path)
        browser = None
        busy_nb = []
        for _ in range(a.repeat):
            rows["no viewer"].append(timed())
            pub = LivePublisher(v, trajectory=cfg.circle(), t_end=cfg.duration)
            rows["viewer, no browser"].append(timed(pub))
            busy_nb.append(pub.busy)
            frames_nb = pub.frames
            v.clear_trace()
            if a.browser:
                if browser is None:
                    from rac.viz.live import wait_for_browser
                    from rac.viz.screenshot import HeadlessBrowser

                    browser = HeadlessBrowser(v.url)
                    if not wait_for_browser(v.server, 60):
                        raise SystemExit("the headless browser did not connect")
                pub = LivePublisher(v, trajectory=cfg.circle(), t_end=cfg.duration)
                rows["viewer + headless Chromium"].append(timed(pub))
                v.clear_trace()
                frames, busy = pub.frames, pub.busy
        if browser is not None:
            browser.close()
    base_w = min(t[0] for t in rows["no viewer"])
    print(f"time inside the publisher (no browser): best {min(busy_nb):.3f} s = "
          f"{100 * min(busy_nb) / base_w:.1f} % of the run without viewer, {frames_nb} frames")
    base_c = min(t[1] for t in rows["no viewer"])
    print("best of", a.repeat, "runs; CPU = this process only (the server and the browser are other processes)")
    for name, ts in rows.items():
        w, c = min(t[0] for t in ts), min(t[1] for t in ts)
        print(f"{name:28s} wall {w:6.3f} s ({100 * (w / base_w - 1):+6.1f} %)   CPU {c:6.3f} s "
              f"({100 * (c / base_c - 1):+6.1f} %)")
    if a.browser:
        print(f"with the browser: {frames} frames, {busy:.3f} s inside the publisher "
              f"({100 * busy / base_w:.1f} % of the run without viewer)")


if __name__ == "__main__":
    main()
