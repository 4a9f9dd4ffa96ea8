"""The offscreen lesson: every step of app/lesson/steps.py played by an input script on the lesson's sandboxes,
drawn into one video with its caption, and a handout.

Written into the folder `atomic_dir` hands out (it replaces DIR when complete):
  lesson.mp4        each step `seconds` long, its caption drawn into the frames (app/lesson/caption.py)
  steps/step_KK.png the frame 0.7 into the step, without the caption (the handout's picture)
  index.md          the handout: one `## ` section per step (caption, equation, what to try, the picture)
A step is played like the window plays it: `Lesson.go(k)`, then a script (its caption, the drag step's drag)
through `app.sandbox.script.ScriptPlayer` on the fixed clock, in the step's slow motion. Deterministic on the CPU.
"""
from pathlib import Path

import numpy as np


def drag_events(sb, seconds, side=False):
    """A drag step's script events: grab a particle below the middle of the cloth as it starts (side: its whole
    edge), pull it up and to the right over 0.4 of the step, let go at three quarters of the step."""
    c = sb.world.cloth
    x = c.x.to_numpy()
    p = x[c.nx // 2, c.ny // 3]
    w, h = sb.width, sb.height
    v = sb.camera.view_proj(w / h) @ np.r_[p, 1.0]
    ndc = v[:3] / v[3]
    px = float(np.clip(round((ndc[0] + 1) / 2 * w - 0.5), 0, w - 1))
    py = float(np.clip(round(h - (ndc[1] + 1) / 2 * h - 0.5), 0, h - 1))       # y from the top
    t0, n = 0.1 * seconds, 8
    ev = [{"t": t0, "grab": {"pixel": [px, py], "side": side}}]
    for k in range(1, n + 1):
        ev.append({"t": t0 + 0.4 * seconds * k / n,
                   "move": {"pixel": [min(w - 1.0, px + 0.2 * w * k / n), max(0.0, py - 0.25 * h * k / n)]}})
    ev.append({"t": 0.75 * seconds, "release": {}})
    return ev


def step_script(lesson, sb, seconds):
    """The current step as an input script: its caption at t = 0 (and a drag step's drag)."""
    from clothlab.app.sandbox.script import parse_script

    ev = [{"t": 0.0, "caption": {"text": sb.caption}}]
    if lesson.step.drag:
        ev += drag_events(sb, seconds, side=lesson.step.drag == "side")
    return parse_script({"events": ev}, f"lesson step {lesson.k + 1}", sb.width, sb.height)


PICTURE_AT = 0.7    # the handout's picture: this far into the step (a drag held, a blow-up shown, the sun still up)


def play_step(lesson, k, seconds, fps, on_frame):
    """Step k: `seconds * fps` frames; on_frame(i, rgb8, caption) for each. -> the picture's rgb8 (PICTURE_AT)."""
    from clothlab.app.sandbox.script import ScriptPlayer
    from clothlab.sim.clock import FixedClock

    sb, _rig = lesson.go(k)
    split, board = lesson.split, lesson.board
    player = ScriptPlayer(step_script(lesson, sb, seconds), sb)
    clock = FixedClock(sb.rate, 1 << 30)        # every step the simulated time asks for: a video never drops one
    frames = max(1, int(round(seconds * fps)))
    pic_at = min(frames - 1, int(PICTURE_AT * frames))
    picture = None
    for i in range(frames):
        n = clock.due((i + 1) / fps * lesson.time_scale)
        before = sb.world.steps
        player.advance(n)
        if board is not None:                            # the fit step: its board instead of the scene
            board.render(sb)
            rgb = board.rgb8()
        elif split is None:
            sb.render()
            rgb = sb.pixels_rgb8()
        else:
            split.advance(sb.world.steps - before)       # the steps the left took (none once it blew up)
            split.render(sb.render())                    # (its labels drawn in)
            rgb = split.rgb8()
        on_frame(i, rgb, sb.caption)
        if i == pic_at:
            picture = rgb
    return picture


def write_lesson(lesson, folder, seconds=2.0, fps=15, log=print):
    """Play every step into `folder` (a fresh folder, e.g. from atomic_dir): lesson.mp4, steps/, index.md."""
    from PIL import Image

    from clothlab.app.lesson.caption import draw_caption
    from clothlab.app.offscreen.video import VideoWriter

    folder = Path(folder)
    (folder / "steps").mkdir(exist_ok=True)
    video = VideoWriter(folder / "lesson.mp4", fps=fps)
    pictures = []
    try:
        for k in range(len(lesson)):
            picture = play_step(lesson, k, seconds, fps, lambda i, rgb, cap: video.add(draw_caption(rgb, cap)))
            pic = folder / "steps" / f"step_{k + 1:02d}.png"
            Image.fromarray(picture).save(pic)
            pictures.append(pic.relative_to(folder).as_posix())
            blown = lesson.sb.status_line()
            log(f"lesson: step {k + 1} of {len(lesson)}: {lesson.step.title}" + (f" ({blown})" if blown else ""))
    except BaseException:
        video.abort()
        raise
    video.close()
    (folder / "index.md").write_text(handout(lesson, pictures, seconds))
    return folder


def handout(lesson, pictures, seconds):
    """The handout: what the video shows, one `## ` section per step."""
    n = len(lesson)
    out = ["# The cloth lesson: the thesis's ideas, one at a time", "",
           f"`lesson.mp4` plays the {n} steps below, {seconds:g} s each, with each step's caption drawn in. In the "
           "window, `clothlab lesson` walks the same steps (Right / Left), and `clothlab lesson --step K` starts "
           "at step K; the panel stays live. The equations are in docs/theory.md.", ""]
    for k, st in enumerate(lesson.steps):
        text = lesson.caption(k).split("\n", 1)[1]
        out += [f"## {k + 1}. {st.title}", "", text, "",
                f"**Equation:** {st.cites} (docs/theory.md)", "",
                f"**Try in the window:** `clothlab lesson --step {k + 1}`, then: {st.try_this}", "",
                f"![step {k + 1}: {st.title}]({pictures[k]})", ""]
    return "\n".join(out)
