"""Fixed update rate (thesis section 3.4, docs/theory.md "The step"): the simulation advances at `rate` steps per
second of (simulated or wall) time independent of the frame rate — catching up when behind, never ahead."""
import math


class FixedClock:
    """Hands out whole steps of 1/rate seconds for the time that passed (`due`), at most max_catchup_steps at
    once; the steps a stall would need beyond that are dropped, not replayed. Refuses (ValueError) rate <= 0 or
    max_catchup_steps < 1."""

    def __init__(self, rate: float = 100.0, max_catchup_steps: int = 10):
        if rate <= 0 or max_catchup_steps < 1:
            raise ValueError("FixedClock needs rate > 0 and max_catchup_steps >= 1")
        self.rate = float(rate)
        self.max_catchup_steps = int(max_catchup_steps)
        self.reset()

    def reset(self):
        """Start counting again from 0 (no steps handed out, none dropped)."""
        self.steps = 0      # steps handed out so far
        self.dropped = 0    # steps skipped by the catch-up cap (a stall is not replayed later)

    def due(self, elapsed_seconds: float) -> int:
        """Steps to run now so that steps + dropped == floor(elapsed * rate), at most max_catchup_steps."""
        target = math.floor(elapsed_seconds * self.rate)
        n = target - self.steps - self.dropped
        if n <= 0:
            return 0          # never ahead (also if elapsed went backwards)
        if n > self.max_catchup_steps:
            self.dropped += n - self.max_catchup_steps
            n = self.max_catchup_steps
        self.steps += n
        return n
