"""Video output for offscreen runs: MP4 (H.264 through imageio-ffmpeg's bundled ffmpeg) or GIF (Pillow).

Written to a temporary file next to the target (`app.offscreen.atomic.temp_name`: it names the owning process,
so a later run sweeps it if this one is killed) and renamed when closed, so a failed run leaves no
half-written video.
"""
import os
from pathlib import Path

import numpy as np

from clothlab.app.errors import UserError

FORMATS = (".mp4", ".gif")


def check_video_path(path):
    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise UserError(f"--video {path}: must end in .mp4 or .gif")
    if p.is_dir():
        raise UserError(f"--video {path}: is a folder; give a file name ending in .mp4 or .gif")
    return p


class VideoWriter:
    def __init__(self, path, fps=30):
        self.path = check_video_path(path)
        from clothlab.app.offscreen.atomic import sweep, temp_name

        self.path.parent.mkdir(parents=True, exist_ok=True)
        sweep(self.path.parent)
        self.fps = float(fps)
        self.tmp = temp_name(self.path, self.path.suffix)
        self._gen = None
        self._gif = []
        self.frames = 0

    def add(self, rgb8):
        """rgb8: (H, W, 3) uint8, row 0 = top (image order)."""
        a = np.ascontiguousarray(rgb8, dtype=np.uint8)
        if self.path.suffix.lower() == ".gif":
            from PIL import Image

            self._gif.append(Image.fromarray(a))
        else:
            if self._gen is None:
                import imageio_ffmpeg

                h, w = a.shape[:2]
                self._size = (w - w % 2, h - h % 2)   # yuv420p needs even sizes
                self._gen = imageio_ffmpeg.write_frames(
                    str(self.tmp), self._size, fps=self.fps, codec="libx264", pix_fmt_out="yuv420p",
                    quality=8, macro_block_size=1, output_params=["-loglevel", "error"])
                self._gen.send(None)
            w, h = self._size
            self._gen.send(np.ascontiguousarray(a[:h, :w]))
        self.frames += 1

    def close(self):
        if self.path.suffix.lower() == ".gif":
            if not self._gif:
                return None
            self._gif[0].save(self.tmp, format="GIF", save_all=True, append_images=self._gif[1:],
                              duration=int(round(1000 / self.fps)), loop=0)
        else:
            if self._gen is None:
                return None
            self._gen.close()
        os.replace(self.tmp, self.path)
        from clothlab.app.offscreen.out_rule import note_file

        note_file(self.path)          # listed in its folder's manifest, where that folder has one
        return self.path

    def abort(self):
        if self._gen is not None:
            try:
                self._gen.close()
            except Exception:
                pass
        self._gif = []
        if self.tmp.exists():
            self.tmp.unlink()
