"""Split screen: the same cloth under two settings side by side, e.g. 1 against 16 relaxation passes.

Two sandboxes of one scene, one size and one camera run the same steps; the frame shows the middle of each one's
image side by side, the left one's on the left, with a thin white line between them, and each half's label at its
top left (one kernel; the labels are drawn once with Pillow, app/lesson/caption.py, and kept while the frame's size
and the labels stay). In the window the pair fills the part right of the panel (`x0`); the columns left of it show
the left image as it is.

`SPLITS` names the comparisons `clothlab run --split NAME` (and the window's C key) offers: the values both halves
get, the values the right half gets on top, and the labels.
"""
import numpy as np
import taichi as ti

# name -> (values of both halves, the right half's values over them, (left label, right label)); the passes are
# compared in the stretch heat map (app/window/teaching_view.py)
SPLITS = {
    "iterations": ({"solver": "gauss-seidel", "iterations": 1, "tethers": False, "view": "stretch"}, {"iterations": 16},
                   ("1 pass", "16 passes")),
    "pcf": ({"shadows": True, "pcf": 1}, {"pcf": 16}, ("PCF 1 tap", "PCF 16 taps")),
    "euler": ({"solver": "explicit", "tethers": False}, {"solver": "xpbd"},
              ("explicit Euler", "Verlet")),
}
SPLIT_CHOICES = ("off", *SPLITS)


@ti.kernel
def _halves(a: ti.template(), b: ti.template(), labels: ti.template(), out: ti.template(), w: ti.i32, h: ti.i32,
            x0: ti.i32):
    hw = (w - x0) // 2                 # each half's width
    src = (w - hw) // 2                # the image's middle hw columns
    mid = x0 + hw
    for x, y in ti.ndrange(w, h):
        if x < x0:
            out[x, y] = a[x, y]
        elif x < mid:
            out[x, y] = a[x - x0 + src, y]
        else:
            out[x, y] = b[x - mid + src, y]
        if x == mid - 1 or x == mid:
            out[x, y] = ti.Vector([1.0, 1.0, 1.0])
        lab = labels[x, y]
        if lab[3] > 0.5:
            out[x, y] = lab.xyz


class SplitView:
    def __init__(self, left, right, labels, keep=()):
        """left, right: Sandboxes of the same scene and size; labels: what each half shows (drawn on each half);
        keep: the panel values the right half keeps when `follow` copies the left's (the compared ones)."""
        self.left, self.right, self.labels = left, right, tuple(labels)
        self.keep = tuple(keep)
        right.camera = left.camera          # one view: the orbit and the fly keys move both halves
        self.image = ti.Vector.field(3, ti.f32, shape=left.renderer.image.shape)
        self.label_img = ti.Vector.field(4, ti.f32, shape=left.renderer.image.shape)   # rgb, 1: drawn
        self._label_key = None

    def compare(self, name):
        """Set up the comparison SPLITS[name]: both halves get its values, the right one its own on top (and keeps
        them while `follow` copies the left's), the labels say which is which; both cloths start again."""
        both, right_only, labels = SPLITS[name]
        where = f"split screen {name}"
        self.left.release()
        for k, v in both.items():
            self.left.set(k, v, where=where)
        self.labels, self.keep = tuple(labels), tuple(right_only)
        self.follow()
        for k, v in right_only.items():
            self.right.set(k, v, where=f"{where} (right half)")
        self.left.reset()
        self.right.reset()

    def advance(self, n):
        """The right half's cloth takes the steps the left one's took (the left is the one the window drives)."""
        return self.right.advance(n)

    def reset(self):
        self.right.reset()

    def follow(self):
        """The right half takes every panel value the left one has, but those it compares (`keep`): what the
        teacher changes on the left (wind, material, lights, ...) changes on both."""
        from clothlab.app.scene.settings_table import SETTINGS

        for name in SETTINGS:
            if name not in self.keep and name != "paused":
                v = self.left.get(name)
                if self.right.get(name) != v:
                    self.right.set(name, list(v) if isinstance(v, tuple) else v, where="split screen")
        if self.right.view != self.left.view:
            self.right.set("view", self.left.view)

    def _labels(self, w, h, x0):
        """The labels' layer for a frame of (w, h) with the pair right of column x0 (drawn only when those change)."""
        key = (w, h, x0, self.labels)
        if key == self._label_key:
            return
        from clothlab.app.lesson.caption import draw_labels

        rgb = draw_labels(np.zeros((h, w, 3), np.uint8), self.labels, x0).astype(np.float32)
        drawn = (rgb.max(axis=2, keepdims=True) > 0).astype(np.float32)
        layer = np.concatenate([rgb / 255.0, drawn], axis=2)[::-1].transpose(1, 0, 2)     # -> [x, y], y up
        full = np.zeros(self.label_img.shape + (4,), np.float32)
        full[:w, :h] = layer
        self.label_img.from_numpy(full)
        self._label_key = key

    def render(self, left_image, x0=0.0):
        """The split frame from the left's rendered image and the right's, drawn now, the pair right of the
        fraction x0 of the width; -> this view's field."""
        w, h = self.left.renderer.size
        self.right.renderer.set_render_scale(self.left.renderer.size[0] / self.left.width)
        c0 = int(round(x0 * w))
        self._labels(w, h, c0)
        _halves(left_image, self.right.render(), self.label_img, self.image, w, h, c0)
        return self.image

    def rgb8(self):
        from clothlab.app.window.teaching_view import image_rgb8

        return image_rgb8(self.image, self.left.renderer.size)
