"""Hold N fps: the window's render scale adapted to the measured frame time while the view moves.

A frame costs `other` (simulation + present: fixed) plus the render, which scales with the pixels drawn:
render(s) ≈ c·s². Per moving frame the controller updates smoothed estimates of `other` and of
c = render_ms / s² (exponential moving averages) and predicts the frame at scale L:
    frame(L) = other + c·L².
With T = 1000 / N ms it keeps the scale unless the prediction leaves the band T·(1 ± band):
  - above T·(1 + band): down to the largest level L with frame(L) <= T (smin if none);
  - below T·(1 − band) with a larger level L that keeps frame(L) <= T·(1 − band): up to the largest such L.
After a change it waits `hold` frames, so that the averages see the new scale. Levels are quantised
(LEVELS, eighths from 1/4 to 1), so a scale is kept for many frames and every cache keyed on it stays valid.

When the view is still (no camera or light motion for `settle` frames) the scale returns to 1: the still
image is exact, and the renderer's incremental frame is cheap at full size. The moving scale is kept, so the
next motion starts at the scale that held the rate before.
"""
from dataclasses import dataclass, field

LEVELS = tuple(k / 8 for k in range(2, 9))       # 0.25, 0.375, ..., 1
# The window's default (clothlab run, the demo): a display's refresh rate. Holding 60 fps keeps the orbiting frame
# close to the presentation floor, where holding 30 fps, about twice the floor, stops at a larger scale; on a slower
# host both run at the smallest scale (docs/performance.md, "The window's frame" has the figures). 0: off.
DEFAULT_FPS = 60


@dataclass
class HoldFps:
    fps: float                      # the frame rate to hold while moving (> 0)
    smin: float = 0.25              # the smallest render scale
    band: float = 0.1               # hysteresis: relative band around the target frame time
    settle: int = 4                 # still frames before the scale returns to 1
    hold: int = 2                   # frames between two changes of the moving scale
    alpha: float = 0.4              # weight of the newest frame in the averages
    moving_scale: float = 1.0       # the scale used while moving
    scale: float = field(default=1.0, init=False)    # the scale of the frame being drawn
    _other: float = field(default=None, init=False)
    _c: float = field(default=None, init=False)
    _still: int = field(default=0, init=False)
    _wait: int = field(default=0, init=False)
    _moving_frame: bool = field(default=False, init=False)

    def __post_init__(self):
        if not self.fps > 0:
            raise ValueError(f"hold fps must be > 0, got {self.fps!r}")
        if not 0 < self.smin <= 1:
            raise ValueError(f"smallest render scale must be in (0, 1], got {self.smin!r}")
        self.levels = tuple(x for x in LEVELS if x >= self.smin - 1e-9) or (1.0,)
        self.smin = self.levels[0]
        self.moving_scale = self._level_at_most(self.moving_scale)

    @property
    def target_ms(self):
        return 1e3 / self.fps

    def _level_at_most(self, s):
        ok = [x for x in self.levels if x <= s + 1e-9]
        return ok[-1] if ok else self.levels[0]

    def before_frame(self, moving):
        """The render scale for this frame: `moving` = the camera or the lights move this frame."""
        if moving:
            self._still = 0
            self.scale = self.moving_scale
        else:
            self._still += 1
            if self._still >= self.settle:
                self.scale = 1.0
        self._moving_frame = bool(moving)
        return self.scale

    def after_frame(self, frame_ms, render_ms):
        """The measured times of the frame just drawn (at self.scale). Only moving frames drawn at the moving
        scale teach the model; returns the moving scale for the next moving frame."""
        if not (self._moving_frame and self.scale == self.moving_scale) or not frame_ms > 0:
            return self.moving_scale
        s = self.scale
        other = max(frame_ms - render_ms, 0.0)
        c = max(render_ms, 0.0) / (s * s)
        a = self.alpha
        self._other = other if self._other is None else (1 - a) * self._other + a * other
        self._c = c if self._c is None else (1 - a) * self._c + a * c
        if self._wait > 0:
            self._wait -= 1
            return self.moving_scale
        T, b = self.target_ms, self.band
        pred = self.predict
        new = s
        if pred(s) > T * (1 + b):
            ok = [x for x in self.levels if pred(x) <= T]
            new = ok[-1] if ok else self.levels[0]
        elif pred(s) < T * (1 - b):
            up = [x for x in self.levels if x > s and pred(x) <= T * (1 - b)]
            if up:
                new = up[-1]
        if new != s:
            self.moving_scale = new
            self.scale = new
            self._wait = self.hold
        return self.moving_scale

    def predict(self, s):
        """Predicted frame time (ms) at scale s from the averages (None before the first moving frame)."""
        if self._c is None:
            return None
        return self._other + self._c * s * s
