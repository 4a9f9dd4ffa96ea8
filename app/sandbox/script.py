"""Input scripts: a timeline of the actions the mouse and the panel produce, for offscreen runs.

Format (JSON):

    {"events": [
      {"t": 0.5, "grab": {"pixel": [x, y]}},             # left button down at pixel (x, y)
      {"t": 0.5, "grab": {"pixel": [x, y], "side": true}},  # Shift + left: the whole handle side
      {"t": 0.6, "move": {"pixel": [x, y]}},             # drag to pixel (x, y)
      {"t": 1.5, "release": {}},                         # button up
      {"t": 2.0, "wind": {"strength": 5, "direction": [1, 0, 0]}},
      {"t": 3.0, "set": {"shadows": false, "pcf": 16}},  # any panel value (app/scene/settings_table.py)
      {"t": 4.0, "step": {}}, {"t": 4.0, "reset": {}},
      {"t": 0.0, "caption": {"text": "Wind: w = s (n . r) n (eq. 3.5)"}}   # drawn into the video ("" clears)
    ]}

`t` is simulated time in seconds. Pixels are image pixels as an image viewer shows them:
x = column from the left, y = row from the TOP (0..W-1, 0..H-1). An event fires before the
first simulation step whose start time is >= t (step index ceil(t * rate)), so replays are exact
and deterministic.
"""
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from clothlab.app.offscreen.budget import MAX_SECONDS
from clothlab.app.errors import UserError
from clothlab.app.scene.settings_table import check_setting, check_wind_direction

KINDS = ("grab", "move", "release", "wind", "set", "step", "reset", "caption")
CAPTION_MAX = 2000      # characters of one caption


@dataclass
class Event:
    t: float
    kind: str
    args: dict = field(default_factory=dict)
    index: int = 0          # position in the file, for messages


@dataclass
class Script:
    path: str
    events: list            # sorted by t (stable: same-t events keep file order)

    def step_index(self, ev, rate):
        """The simulation step before which `ev` fires."""
        return max(0, math.ceil(ev.t * rate - 1e-9))


def _is_num(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pixel(v, where, width, height):
    ok = (isinstance(v, (list, tuple)) and len(v) == 2 and all(_is_num(c) for c in v))
    if ok and width is not None:
        ok = 0 <= v[0] <= width - 1 and 0 <= v[1] <= height - 1
    if not ok:
        rng = f" inside 0..{width - 1}, 0..{height - 1}" if width is not None else ""
        raise UserError(f"{where}.pixel must be [x, y]{rng}, got {v!r}")
    return float(v[0]), float(v[1])


def _only_keys(d, allowed, where):
    if not isinstance(d, dict):
        raise UserError(f"{where} must be an object {{...}}, got {d!r}")
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise UserError(f"{where}: unknown field {extra[0]!r} (allowed: {', '.join(allowed) or 'none'})")


def parse_script(data, name="script", width=None, height=None) -> Script:
    """Validate a decoded script; every error names the bad field, e.g. `events[2].grab.pixel`."""
    pre = f"script {name}"
    if not isinstance(data, dict) or "events" not in data:
        raise UserError(f"{pre}: must be an object with an \"events\" list")
    _only_keys(data, ("events",), pre)
    evs = data["events"]
    if not isinstance(evs, list):
        raise UserError(f"{pre}: events must be a list, got {type(evs).__name__}")
    out = []
    for i, e in enumerate(evs):
        where = f"{pre}: events[{i}]"
        if not isinstance(e, dict):
            raise UserError(f"{where} must be an object like {{\"t\": 0.5, \"grab\": {{...}}}}")
        if "t" not in e:
            raise UserError(f"{where}.t is required (simulated seconds)")
        t = e["t"]
        if not _is_num(t) or not 0 <= t <= MAX_SECONDS:
            raise UserError(f"{where}.t must be a number >= 0 and <= {MAX_SECONDS:g} s (the work budget), got {t!r}")
        kinds = [k for k in e if k != "t"]
        if len(kinds) != 1 or kinds[0] not in KINDS:
            bad = [k for k in kinds if k not in KINDS]
            what = f"unknown action {bad[0]!r}" if bad else f"needs exactly one action, got {len(kinds)}"
            raise UserError(f"{where}: {what} (one of: {', '.join(KINDS)})")
        kind = kinds[0]
        a = e[kind]
        w = f"{where}.{kind}"
        if kind in ("grab", "move"):
            _only_keys(a, ("pixel", "side") if kind == "grab" else ("pixel",), w)
            if "pixel" not in a:
                raise UserError(f"{w}.pixel is required ([x, y], y from the top)")
            args = {"pixel": _pixel(a["pixel"], w, width, height)}
            if kind == "grab":
                side = a.get("side", False)
                if not isinstance(side, bool):
                    raise UserError(f"{w}.side must be true or false, got {side!r}")
                args["side"] = side
        elif kind == "wind":
            _only_keys(a, ("strength", "direction"), w)
            if not a:
                raise UserError(f"{w} needs strength and/or direction")
            args = {}
            if "strength" in a:
                v = a["strength"]
                if not _is_num(v) or not 0 <= v <= 100:
                    raise UserError(f"{w}.strength must be a number in 0..100, got {v!r}")
                args["strength"] = float(v)
            if "direction" in a:
                args["direction"] = check_wind_direction(a["direction"], f"{w}.direction")
        elif kind == "set":
            if not isinstance(a, dict) or not a:
                raise UserError(f"{w} must be a non-empty object of panel values, e.g. {{\"shadows\": false}}")
            args = {k: check_setting(k, v, w) for k, v in a.items()}
        elif kind == "caption":
            _only_keys(a, ("text",), w)
            text = a.get("text")
            if not isinstance(text, str) or len(text) > CAPTION_MAX:
                raise UserError(f"{w}.text must be a string of at most {CAPTION_MAX} characters (\"\" clears), "
                                f"got {text!r:.60}")
            args = {"text": text}
        else:  # release, step, reset
            _only_keys(a, (), w)
            args = {}
        out.append(Event(float(t), kind, args, i))
    out.sort(key=lambda ev: ev.t)   # stable
    _check_grab_order(out, pre)
    return Script(name, out)


def _check_grab_order(events, pre):
    """A move needs a held grab; a grab needs the previous one released — like a real mouse."""
    held = False
    for ev in events:
        where = f"{pre}: events[{ev.index}].{ev.kind}"
        if ev.kind == "grab":
            if held:
                raise UserError(f"{where}: a grab is already held at t={ev.t:g} (add a release first)")
            held = True
        elif ev.kind == "move" and not held:
            raise UserError(f"{where}: no grab is held at t={ev.t:g} (add a grab before it)")
        elif ev.kind == "release":
            held = False
        elif ev.kind == "reset":
            held = False


def load_script(path, width=None, height=None) -> Script:
    from clothlab.app.scene.config import read_text

    p = Path(path)
    text = read_text(p, "script")       # UTF-8, bounded size and nesting (json recurses per level)
    try:
        data = json.loads(text)
    except ValueError as e:            # JSONDecodeError, or an integer of over 4300 digits
        raise UserError(f"script {p.name}: not valid JSON ({e})") from None
    return parse_script(data, p.name, width, height)


class ScriptPlayer:
    """Runs a Script against a `app.sandbox.actions.Sandbox`: the same calls the mouse and panel make.

    The timeline counts fixed-clock steps from the start of the run (t = steps / rate), also while
    the simulation is paused or after a reset, so `t` is the time in the rendered video.
    """

    def __init__(self, script, sandbox, log=None):
        self.script = script
        self.sb = sandbox
        self.rate = sandbox.rate
        self.k = 0                      # timeline steps so far
        self.pending = list(script.events)
        self.log = log or (lambda msg: None)
        self.missed = []                # grabs that hit no cloth (event indices)

    def _fire(self, ev):
        sb = self.sb
        a = ev.args
        if ev.kind == "grab":
            px, py = a["pixel"]
            if sb.grab_at(px, py, side=a["side"]) is None:
                self.missed.append(ev.index)
                self.log(f"script {self.script.path}: events[{ev.index}] grab at pixel {list(a['pixel'])} hits no cloth")
        elif ev.kind == "move":
            sb.move_to(*a["pixel"])
        elif ev.kind == "release":
            sb.release()
        elif ev.kind == "wind":
            sb.set_wind(a.get("strength"), a.get("direction"))
        elif ev.kind == "set":
            for k, v in a.items():
                sb.set(k, v, where=f"script {self.script.path}: events[{ev.index}].set")
        elif ev.kind == "step":
            sb.single_step()
        elif ev.kind == "reset":
            sb.reset()
        elif ev.kind == "caption":
            sb.caption = a["text"]

    def advance(self, n):
        """Advance the timeline by n fixed steps, firing each event just before its step."""
        end = self.k + int(n)
        while True:
            while self.pending and self.script.step_index(self.pending[0], self.rate) <= self.k:
                self._fire(self.pending.pop(0))
            nxt = self.script.step_index(self.pending[0], self.rate) if self.pending else end
            m = min(nxt, end) - self.k
            if m > 0:
                self.sb.advance(m)
                self.k += m
            if self.k >= end:
                return

    @property
    def duration_s(self):
        """Simulated time until the last event (a run should last at least this long)."""
        return max((e.t for e in self.script.events), default=0.0)
