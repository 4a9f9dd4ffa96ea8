"""`clothlab render --script input.json [--video out.mp4|out.gif]`: the hooks plugged into cmd_render's frame loop.

The script drives a `app.sandbox.actions.Sandbox` (the controller the window uses) through `ScriptPlayer`,
whose `advance` replaces the loop's world.advance so events fire at their exact step; every frame
can be appended to a video. Deterministic on the CPU: same scene, seed and script -> same frames.
"""
import sys

import numpy as np

from clothlab.app.errors import UserError


def add_arguments(p):
    p.add_argument("--script", metavar="input.json", default=None,
                   help="input script: timeline of grab/move/release/wind/set events (see README)")
    p.add_argument("--video", metavar="out.mp4|out.gif", default=None,
                   help="also write every frame to an MP4 (H.264, imageio-ffmpeg) or GIF")
    from clothlab.app.scene.config import seed_arg

    p.add_argument("--seed", type=seed_arg, default=None,
                   help="scene seed (cloth jitter), 0..2^32-1; default: the scene's")


def check_arguments(args):
    from clothlab.app.offscreen.video import check_video_path

    if getattr(args, "video", None):
        check_video_path(args.video)
    if getattr(args, "script", None):
        from clothlab.app.sandbox.script import load_script

        script = load_script(args.script)   # syntax and fields now; pixel ranges once the size is known
        check_materials(script)


def check_materials(script):
    """Every material a script's `set` events switch to is read now, as it will be when the event fires: a
    missing or corrupt map is refused before any work, not in the middle of the render."""
    from clothlab.render.errors import RenderError
    from clothlab.render.material import load_material

    for ev in script.events:
        m = ev.args.get("material") if ev.kind == "set" else None
        if m is not None and m != "plain":
            try:
                load_material(m)
            except RenderError as e:
                raise UserError(f"script {script.path}: events[{ev.index}].set.material: {e}") from None


class ScriptHooks:
    def __init__(self, args, scene, world, renderer, camera):
        from clothlab.app.sandbox.actions import Sandbox
        from clothlab.app.sandbox.script import ScriptPlayer, load_script
        from clothlab.app.scene.scene_render import lights_for

        self.sb = Sandbox(scene, world, renderer, camera, lights_fn=lights_for)
        if getattr(args, "material", None):
            self.sb.material = args.material
        st = renderer.settings
        self.player = None
        if args.script:
            script = load_script(args.script, st.width, st.height)
            self.player = ScriptPlayer(script, self.sb, log=lambda m: print(m, file=sys.stderr))
            end = args.frames / args.fps
            late = [e for e in script.events if e.t > end]
            if late:
                print(f"script {script.path}: {len(late)} event(s) after the last frame (t > {end:g} s) "
                      f"will not fire; use more --frames", file=sys.stderr)
        self.video = None
        if args.video:
            from clothlab.app.offscreen.video import VideoWriter

            self.video = VideoWriter(args.video, fps=args.fps)
        from tqdm import tqdm

        self.bar = tqdm(total=args.frames, desc="render", unit="frame", disable=None, file=sys.stderr)

    @property
    def render_all(self):
        return self.video is not None

    def advance(self, n):
        if self.player is not None:
            self.player.advance(n)
        else:
            self.sb.advance(n)

    def lights(self, k, t):
        return self.sb.lights()

    def wrap(self, on_frame):
        def hook(k, renderer):
            if on_frame is not None:
                on_frame(k, renderer)
            if self.video is not None:           # with the script's caption (its caption events) drawn in
                from clothlab.app.lesson.caption import draw_caption

                self.video.add(draw_caption(to_rgb8(renderer), self.sb.caption))
            self.bar.update(1)
        return hook

    def finish(self):
        self.bar.close()
        if self.video is not None:
            path = self.video.close()
            if path is None:
                raise UserError(f"--video {self.video.path}: no frames were rendered")
            return f", video {path} ({self.video.frames} frames)"
        return ""

    def abort(self):
        self.bar.close()
        if self.video is not None:
            self.video.abort()


def to_rgb8(renderer):
    """The renderer's image as (H, W, 3) uint8 in image order, exactly as Renderer.save_png quantises it."""
    return np.clip(renderer.pixels() * 255.0 + 0.5, 0, 255).astype(np.uint8)
