"""Split screen: the same cloth under two settings side by side, e.g. 1 against 16 relaxation passes.

Two sandboxes of one scene, one size and one camera run the same steps; the frame shows the middle of each one's
image side by side, the left one's on the left, with a thin white line between them (one kernel). In the window
the pair fills the part right of the panel (`x0`); the columns left of it show the left image as it is.
"""
import taichi as ti


@ti.kernel
def _halves(a: ti.template(), b: ti.template(), out: ti.template(), w: ti.i32, h: ti.i32, x0: ti.i32):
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


class SplitView:
    def __init__(self, left, right, labels):
        """left, right: Sandboxes of the same scene and size; labels: what each half shows (the caption says)."""
        self.left, self.right, self.labels = left, right, tuple(labels)
        right.camera = left.camera          # one view: the orbit and the fly keys move both halves
        self.image = ti.Vector.field(3, ti.f32, shape=left.renderer.image.shape)

    def advance(self, n):
        """The right half's cloth takes the steps the left one's took (the left is the one the window drives)."""
        return self.right.advance(n)

    def reset(self):
        self.right.reset()

    def render(self, left_image, x0=0.0):
        """The split frame from the left's rendered image and the right's, drawn now, the pair right of the
        fraction x0 of the width; -> this view's field."""
        w, h = self.left.renderer.size
        self.right.renderer.set_render_scale(self.left.renderer.size[0] / self.left.width)
        _halves(left_image, self.right.render(), self.image, w, h, int(round(x0 * w)))
        return self.image

    def rgb8(self):
        from clothlab.app.window.teaching_view import image_rgb8

        return image_rgb8(self.image, self.left.renderer.size)
