"""The lesson controller: walks app/lesson/steps.py's table on `Sandbox`es, for the window and offscreen alike.

`Lesson.go(k)` makes step k current: the sandbox of the step's scene (built on first use, kept for going back),
the panel reset to BASE plus the step's values, the cloth and camera back at their start, and the caption set
on the sandbox (`sb.caption`, what the window and the video draw). The same call serves the window's arrow keys
and the offscreen lesson, so both show the same thing.
"""
from clothlab.app.lesson.steps import BASE, FITTED, STEPS


class Lesson:
    def __init__(self, build, material="plain", steps=STEPS, on_build=None, blow_up_after_s=1.5, board_period_s=4.0):
        """build(scene name) -> (Sandbox, CameraRig); material: the fitted folder the steps' FITTED means
        ('plain' when none); on_build(scene) is called before a scene is built (the window says so);
        blow_up_after_s: wall (or video) seconds into a slow-motion step at which its cloth blows up;
        board_period_s: simulated seconds each page of the fit step's board shows."""
        if not steps:
            raise ValueError("a lesson needs at least one step")
        self.build = build
        self.material = material
        self.steps = list(steps)
        self.on_build = on_build
        self.k = None
        self.sb = self.rig = None
        self.blow_up_after_s = float(blow_up_after_s)
        self.time_scale = 1.0         # simulated seconds per wall second in the current step
        self._scales = {}             # step -> its time scale, once it has been shown
        self.split = None             # app.window.window.split_view.SplitView while a split-screen step is current
        self.board = None             # app.lesson.fit_board.FitBoard while the fit step is current (drawn instead
        self._board = None            # of the scene)
        self.board_period_s = float(board_period_s)
        self._splits = {}
        self._built = {}

    def __len__(self):
        return len(self.steps)

    @property
    def step(self):
        return self.steps[self.k]

    def sandbox(self, scene, key=None):
        """The sandbox of `scene` (key: a second one of it, for the right half of a split screen)."""
        k = scene if key is None else (scene, key)
        if k not in self._built:
            if self.on_build is not None:
                self.on_build(scene)
            self._built[k] = self.build(scene)
        return self._built[k]

    def _configure(self, sb, values, where):
        for name, value in values.items():
            if name == "material" and value == FITTED:
                value = self.material
            if name == "wind_direction":
                value = list(value)
            if sb.get(name) != value or name in ("pins", "time_of_day"):
                sb.set(name, value, where=where)

    def go(self, k):
        """Make step k (0-based, clamped to the table) current; -> (Sandbox, CameraRig)."""
        k = max(0, min(int(k), len(self.steps) - 1))
        st = self.steps[k]
        sb, rig = self.sandbox(st.scene)
        sb.release()
        self._configure(sb, {**BASE, **st.settings}, f"lesson step {k + 1}")
        sb.set("view", st.view)
        self.split = None
        if st.compare:
            right, _ = self.sandbox(st.scene, "right")
            self._configure(right, {**BASE, **st.settings, **st.compare}, f"lesson step {k + 1} (right half)")
            right.set("view", st.view)
            right.reset()
            right.paused = False
            if st.scene not in self._splits:
                from clothlab.app.window.split_view import SplitView

                self._splits[st.scene] = SplitView(sb, right, st.labels)
            self.split = self._splits[st.scene]
            self.split.labels = tuple(st.labels)
        self.board = None
        if st.board == "fit":
            if self._board is None:
                from clothlab.app.lesson.fit_board import FitBoard

                self._board = FitBoard(self.material, sb.renderer.image.shape, self.board_period_s)
            self.board = self._board
        sb.reset()                      # the start of the scene; pins found on the cloth as it starts
        sb.paused = False
        rig.reset()
        self.k, self.sb, self.rig = k, sb, rig
        self.time_scale = self._scales[k] = self._slow_motion(sb) if st.slow_motion else 1.0
        sb.caption = self.caption()
        return sb, rig

    def _slow_motion(self, sb):
        return blow_up_time_scale(sb, self.blow_up_after_s)

    def caption(self, k=None):
        """'K/N title (cites)' and the step's sentences, its numbers filled in from the sandbox."""
        k = self.k if k is None else k
        st = self.steps[k]
        sb = self._built[st.scene][0] if st.scene in self._built else self.sb
        slow = self._scales.get(k, 1.0)
        text = (st.caption.format(dt=sb.world.params.dt, stable_dt=sb.stable_dt(), slow=slow) if sb is not None
                else st.caption)
        return f"{k + 1}/{len(self.steps)} {st.title} ({st.cites})\n{text}"

    def position(self):
        """What `clothlab lesson` prints on exit."""
        return f"lesson: step {self.k + 1} of {len(self.steps)}"


def blow_up_time_scale(sb, after_s, limit=1000):
    """The time scale (simulated seconds per wall second, at most 1) at which sb's cloth blows up `after_s` wall
    seconds after its start: the steps to the blow-up counted by running it once (then back to the start), so
    the scale fits any cloth size. A cloth that holds for `limit` steps plays at limit steps per after_s."""
    n = 0
    while sb.blown_up_at is None and n < limit:
        sb.advance(1)
        n += 1
    sb.reset()
    sb.paused = False
    return min(1.0, n * sb.world.params.dt / after_s)
