"""Guards of the simulators: refuse a run whose record would not fit in memory, and stop
an error-controlled integrator whose step has collapsed, early and with the reason.
"""

from __future__ import annotations

import os

from ..errors import Advice, IntegratorStalledError, ResourceError

#: the stall monitor compares the time covered by the last WINDOW steps...
WINDOW = 2000
#: ... every CHECK_EVERY steps
CHECK_EVERY = 250
#: a run is stopped when, at the recent mean step, it would need more than FACTOR * max_steps steps
FACTOR = 4


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - non-POSIX
        return None


def record_bytes(controller, n_samples: int) -> int:
    """Estimated peak bytes of recording ``n_samples`` samples of ``controller``'s run.

    Per sample: q, q̇, τ (n each), θ̂ (p), x, x_d (k each), e (m), and the adaptive law's
    signals v, a, ρ (n each), w, σ, V, and for a pose task (m = 6) the desired rotation R_d (9);
    float64, and twice that because the result is cut out of the preallocated arrays at the end.
    """
    n, p = int(controller.n), int(controller.p)
    task = controller.task  # None: a joint-space controller (counted as m = n, an upper bound)
    m = int(task.dim) if task is not None else n
    floats = 3 * n + p + 3 * m + 3 * n + 3 + (9 if m == 6 else 0)
    return 2 * 8 * floats * int(n_samples)


def _gib(b: float) -> str:
    return f"{b / 2**30:.3g} GiB"


def check_memory(controller, duration: float, output_period: float, available: int | None = None) -> None:
    """ResourceError if recording the run (a sample every ``output_period`` s: a simulator's output period
    or a sampled loop's control period dt) would need more memory than is available."""
    n_samples = int(round(duration / output_period)) + 1
    need = record_bytes(controller, n_samples)
    avail = available_memory() if available is None else available
    if avail is not None and need > avail:
        raise ResourceError(
            f"duration = {duration:g} s at an output period of {output_period:g} s is {n_samples:.3g} samples; "
            f"recording them needs about {_gib(need)}, more than the {_gib(avail)} of memory available"
        ).advise(Advice("duration", "shorten the duration or lengthen the output period", "shorten --duration"))


#: what a stalled integrator's message suggests (a command shows the advice it has options for)
STALL_ADVICE = (
    Advice("sigma_width", "for eq. (23)'s jump in sigma set sigma_width > 0 (e.g. 0.01)",
           "for eq. (23)'s jump in sigma set --sigma-width > 0 (e.g. 0.01)"),
    Advice("method", "or try method='Radau'", "or try --method Radau"),
    Advice("rate", "or run the sampled loop (simulate_sampled)", "or run the sampled loop (e.g. --rate 1000)"),
)


def stall_monitor(method: str, t_end: float, max_steps: int):
    """A callable ``(steps, solver)`` that raises IntegratorStalledError once the step has collapsed.

    Every CHECK_EVERY steps it takes the mean step over the last WINDOW steps; if the
    rest of the run would need more than FACTOR * ``max_steps`` steps at that rate, the
    run would exhaust its budget anyway, so it stops now (seconds instead of minutes).
    """
    marks: dict[int, float] = {}

    def monitor(steps: int, solver) -> None:
        if steps % CHECK_EVERY:
            return
        t = float(solver.t)
        marks[steps] = t
        old = marks.pop(steps - WINDOW, None)
        if old is None:
            return
        mean = (t - old) / WINDOW
        remaining = t_end - t
        needed = remaining / mean if mean > 0 else float("inf")
        if steps + needed > FACTOR * max_steps:
            h = getattr(solver, "step_size", None)
            raise IntegratorStalledError(
                t, f"the {method} integrator's step has collapsed (now {h if h is not None else mean:.2g} s, mean "
                f"{mean:.2g} s over the last {WINDOW} steps): the remaining {remaining:.3g} s would need about "
                f"{needed:.2g} more steps, far beyond max_steps = {max_steps}. The closed loop is stiff or "
                "discontinuous here"
            ).advise(*STALL_ADVICE)

    return monitor
