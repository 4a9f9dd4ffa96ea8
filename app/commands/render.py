"""`clothlab render`: simulate a scene offscreen for N frames and write the last frame (or every frame) as PNG.

    clothlab render --scene NAME --out FILE.png [--frames N] [--width W --height H] [--material DIR|plain]
                    [--no-shadows] [--no-normal-map] [--pcf 1|9|16] [--shadow-size S]
                    [--antialias edges|off] [--thesis-look]
                    [--light sun|point|spot|all] [--time-of-day H] [--arch cpu|gpu]

The frame loop and the run itself are app/offscreen/frames.py (the demo shares them); this file is the command's
arguments.
"""
import argparse

CONTRACT = """\
contract:
  refused (one line on stderr, exit 2, nothing written, before any simulating or rendering): an
    unknown scene or option, a scene file with an unknown field or a bad value (non-finite numbers
    or vectors, out-of-range values, a zero light or wind direction, a camera 'up' along the view),
    a bad input script, --out not ending in .png or /, an --out or --video that is a folder where a
    file is wanted (--out results or photos.png naming an existing folder: frames go into a folder
    only with the trailing slash, results/), lies under a file, cannot be created (e.g. /proc/x), is a
    symbolic link, or is, holds or lies inside an input (the scene and the files it names,
    --material, --script, the material cache); an --out DIR/ that holds anything clothlab did not
    write there (the folder rule: DIR/.clothlab-manifest.json lists what it wrote); an --export
    place that is a folder, --seed outside 0..2^32-1, a run beyond the work budget (at most 1e7 steps
    (--frames / --fps x rate), 1e11 particle-steps, 1e5 frames, 1e11 pixels: width x height x frames
    drawn).
  written: --out FILE.png: the last frame, renamed into place when complete. --out DIR/: every frame
    as DIR/frame_00000.png ... and DIR/.clothlab-manifest.json; DIR is replaced as a whole when the
    run completes (no frame of an older render survives). --video: MP4 or GIF, renamed into place
    when complete. --export FMT:
    the cloth mesh of each frame as DIR/cloth_00000.FMT ... (or FILE.FMT) and the colliders once. An interrupted
    or killed run leaves only hidden .NAME.clothlab-tmp-PID-* temporaries beside the output, which
    the next run removes. Permissions follow the umask.
  Ctrl-C stops the run within a fraction of a second (exit 130; temporaries removed).
  exit codes: 0 done, 2 refused input, 130 interrupted."""


def register(sub):
    from clothlab.app.commands.cli import add_arch

    p = sub.add_parser("render", help="offscreen rendering of a scene to PNG (last frame or every frame)",
                       description="Simulate a scene for N frames at the fixed rate and render it with the "
                                   "per-pixel renderer (Blinn-Phong, normal maps, PCF shadow maps).",
                       epilog=CONTRACT, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", required=True, help="scene name (assets/scenes/NAME.toml) or path to a .toml")
    p.add_argument("--out", required=True, help="FILE.png for the last frame, or DIR/ (with the trailing slash) for "
                   "DIR/frame_00000.png ...; DIR is replaced as a whole if it is empty or holds only what "
                   "clothlab wrote there")
    p.add_argument("--frames", type=int, default=60, help="frames to simulate (default 60)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per simulated second (default 30)")
    p.add_argument("--width", type=int, default=None, help="image width (default: scene [render] or 1280)")
    p.add_argument("--height", type=int, default=None, help="image height (default: scene [render] or 720)")
    p.add_argument("--material", default=None, metavar="DIR|plain",
                   help="a `clothlab fit` output folder for the cloth, or 'plain' for plain texture mapping "
                        "(default: the scene's [render] material, else the bundled fitted wool, as in the window "
                        "and the demo; fitted on first use, then cached)")
    p.add_argument("--no-shadows", action="store_true", help="switch shadow mapping off")
    p.add_argument("--no-normal-map", action="store_true", help="plain texture mapping (no normal map)")
    from clothlab.render.settings import RenderSettings      # no Taichi import: the defaults the help quotes

    d = RenderSettings()
    p.add_argument("--pcf", type=int, choices=[1, 9, 16], default=None,
                   help=f"PCF taps (default: scene [render] or {d.pcf})")
    p.add_argument("--shadow-size", type=int, default=None,
                   help=f"shadow map size in texels (default: scene [render] or {d.shadow_size})")
    p.add_argument("--light", choices=["sun", "point", "spot", "all"], default=None,
                   help="which of the scene's lights to use (default all)")
    p.add_argument("--time-of-day", type=float, default=None, help="hours 0..24 for the sun and moon")
    p.add_argument("--antialias", choices=["edges", "off"], default=None,
                   help=f"coverage samples at edges, or one sample per pixel (default: scene [render] or "
                        f"{d.antialias})")
    p.add_argument("--thesis-look", action="store_true",
                   help="the thesis's lighting model, eq. 2.10 exactly: constant ambient, opaque cloth, no "
                        "anti-aliasing (RenderSettings.thesis())")
    p.add_argument("--res", type=int, default=None, help="cloth resolution override (N x N particles)")
    from clothlab.app.offscreen.export import FORMATS

    p.add_argument("--export", choices=FORMATS, default=None,
                   help="also write the cloth mesh of each rendered frame (DIR/cloth_00000.FMT ..., or FILE.FMT "
                        "beside FILE.png) and the colliders once (DIR/colliders.FMT or FILE_colliders.FMT)")
    from clothlab.app.offscreen.scripted_render import add_arguments
    add_arguments(p)     # --script input.json, --video out.mp4|out.gif, --seed
    add_arch(p)
    p.set_defaults(func=run)
    return p


def run(args):
    from clothlab.app.offscreen.frames import render

    return render(args)
