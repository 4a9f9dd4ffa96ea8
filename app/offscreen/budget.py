"""The work budget: what one run may ask for, checked before any work starts, and the stepping loop that
lets Ctrl-C through.

Every command computes the steps, particle-steps, frames and pixels it is asked for from its arguments and
refuses a run beyond these caps with one line (exit 2) before it simulates, renders or writes anything:

    steps            <= 10^7   fixed steps in one run (10^5 simulated s at 100 steps/s)
    particle-steps   <= 10^11  particles x steps (a 1024 x 1024 cloth for about 95,000 steps)
    frames           <= 10^5   frames of one render (or demo)
    pixels           <= 10^11  width x height x frames drawn

Stepping runs in slices whose wall time stays near `SLICE_S`: the step kernels run many steps per launch,
and Python sees a KeyboardInterrupt only between launches, so a long run stops within a fraction of a
second of Ctrl-C (the command then exits 130 and removes its temporaries).
"""
import math
import time

from clothlab.app.errors import UserError

MAX_STEPS = 10_000_000
MAX_PARTICLE_STEPS = 10 ** 11
MAX_FRAMES = 100_000
MAX_PIXELS = 10 ** 11
MAX_SECONDS = 1e5
"""Longest simulated time of a run (MAX_STEPS at 100 steps/s): `simulate --seconds`, script event times."""

SLICE_S = 0.1
"""Target wall seconds of one stepping launch: Ctrl-C is seen at the end of the launch under way."""


def _fmt(v):
    return f"{v:.3g}" if v >= 1e6 or v != int(v) else f"{int(v)}"


def check_work(what: str, steps: float = 0.0, particles: int = 1, frames: float = 0.0, pixels: float = 0.0):
    """Refuse a run that exceeds the budget, one line naming what was asked (`what`: the flags that set it,
    e.g. "--frames 1 at --fps 1e-300"). Counts may be floats (inf or 1e300 are refused, not converted)."""
    asked = [("steps", steps, MAX_STEPS), ("particle-steps", float(steps) * particles, MAX_PARTICLE_STEPS),
             ("frames", frames, MAX_FRAMES), ("pixels", pixels, MAX_PIXELS)]
    for name, v, cap in asked:
        v = float(v)
        if not math.isfinite(v) or v > cap:
            raise UserError(f"{what} asks for {_fmt(v) if math.isfinite(v) else v} {name}, beyond the work budget "
                            f"of {_fmt(cap)} {name} per run (see --help)")


class Sliced:
    """advance(n) in slices: calls advance(k) until n steps are done, k chosen so that each call takes about
    `slice_s` of wall time (doubling from 1 while calls are quick, cut back when slow) and kept from one call
    to the next (a render's few steps a frame go in one launch once warm). The same steps in the same order
    as one advance(n): the world's step kernels give identical results however a run is sliced.
    on_slice(k) after each call (a progress bar)."""

    def __init__(self, advance, on_slice=None, slice_s: float = SLICE_S):
        self.advance, self.on_slice, self.slice_s = advance, on_slice, slice_s
        self.k = 1

    def __call__(self, n: int):
        n = int(n)
        while n > 0:
            m = min(self.k, n)
            t0 = time.perf_counter()
            self.advance(m)
            dt = time.perf_counter() - t0
            n -= m
            if self.on_slice is not None:
                self.on_slice(m)
            if dt < self.slice_s / 2 and m == self.k:
                self.k *= 2
            elif dt > self.slice_s and self.k > 1:
                self.k = max(1, int(m * self.slice_s / dt))


def step_bar(total: int, desc: str):
    """A progress bar of steps on stderr, shown only when stderr is a terminal."""
    import sys

    from tqdm import tqdm

    return tqdm(total=int(total), desc=desc, unit="step", disable=None, file=sys.stderr)
