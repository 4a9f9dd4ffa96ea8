"""Texture sampling and tangent-space normal mapping (docs/theory.md eq. 2.11–2.13).

Textures are Vector fields indexed [col, row-from-bottom]; texel (c, r) sits at uv = (c/(W−1), r/(H−1))
(docs/ARCHITECTURE.md). Sampling is bilinear and tiled (wrap), uv already multiplied by the uv scale.

Normal maps are decoded at upload (render/material.py: eq. 2.11, DirectX green flipped into the
OpenGL frame), so the kernel only interpolates. Eq. 2.12 moves l and v into tangent space with the
matrix of rows (t, b, n); here the texel normal is moved out instead, n' = t·x + b·y + n·z, which gives
the same dot products n'·l = n_tex·(TBN l) because TBN is orthonormal (t ⟂ n by construction, b = n × t).
"""
import numpy as np
import taichi as ti


@ti.func
def texel3(tex: ti.template(), o: ti.template(), c, r):
    """Components o..o+2 of texel (c, r) of a packed texture field (a ti.func)."""
    return ti.Vector([tex[c, r][o], tex[c, r][o + 1], tex[c, r][o + 2]])


@ti.func
def _texel_coords(w, h, u, v):
    """Bilinear, wrapping (tiled) footprint of (u, v) in a (w, h) map: corner texels and weights."""
    fu = (u - ti.floor(u)) * (w - 1)
    fv = (v - ti.floor(v)) * (h - 1)
    c0 = ti.cast(ti.floor(fu), ti.i32)
    r0 = ti.cast(ti.floor(fv), ti.i32)
    tu, tv = fu - c0, fv - r0
    c0 = ti.math.clamp(c0, 0, w - 1)
    r0 = ti.math.clamp(r0, 0, h - 1)
    c1 = c0 + 1 if c0 + 1 < w else 0          # (c0 + 1) % w for c0 in [0, w): no integer division
    r1 = r0 + 1 if r0 + 1 < h else 0
    return c0, r0, c1, r1, tu, tv


@ti.func
def _lerp2(tex: ti.template(), o: ti.template(), c0, r0, c1, r1, tu, tv):
    return ((texel3(tex, o, c0, r0) * (1 - tu) + texel3(tex, o, c1, r0) * tu) * (1 - tv)
            + (texel3(tex, o, c0, r1) * (1 - tu) + texel3(tex, o, c1, r1) * tu) * tv)


@ti.func
def sample_packed(tex: ti.template(), o: ti.template(), w, h, u, v):
    """Bilinear, wrapping (tiled) sample at (u, v) of the (w, h) map stored in components o..o+2 of a PackedTextures field."""
    c0, r0, c1, r1, tu, tv = _texel_coords(w, h, u, v)
    return _lerp2(tex, o, c0, r0, c1, r1, tu, tv)


@ti.func
def sample_packed4(tex: ti.template(), w, h, u, v):
    """sample_packed of all four maps when they share the size (w, h) (the fit writes them so): the
    footprint is computed once instead of four times, each map's blend is the same expression."""
    c0, r0, c1, r1, tu, tv = _texel_coords(w, h, u, v)
    # one 12-wide blend of the four corner texels (the same expression per component as _lerp2, in fewer
    # IR nodes: the front end builds this kernel faster)
    b = ((tex[c0, r0] * (1 - tu) + tex[c1, r0] * tu) * (1 - tv)
         + (tex[c0, r1] * (1 - tu) + tex[c1, r1] * tu) * tv)
    return (ti.Vector([b[0], b[1], b[2]]), ti.Vector([b[3], b[4], b[5]]), ti.Vector([b[6], b[7], b[8]]),
            ti.Vector([b[9], b[10], b[11]]))


@ti.func
def perturb_normal(n, t, tex_n):
    """eq. 2.12–2.13: texel normal (tangent space) → world with the frame t, b = n × t, n."""
    t2 = t - n * n.dot(t)          # interpolated frames drift: re-orthogonalise per pixel
    lt = t2.norm()
    res = n
    if lt > 1e-8:
        t2 = t2 / lt
        b = n.cross(t2)
        m = t2 * tex_n[0] + b * tex_n[1] + n * tex_n[2]
        lm = m.norm()
        if lm > 1e-8:
            res = m / lm
    return res


def to_field_layout(img):
    """(H, W, C) image (row 0 = top) → (W, H, C) array for a field indexed [col, row-from-bottom]."""
    a = np.asarray(img, np.float32)
    if a.ndim == 2:
        a = a[..., None]
    return np.ascontiguousarray(a[::-1].transpose(1, 0, 2))


class PackedTextures:
    """The cloth material's four maps (albedo, ambient, specular, normal) interleaved in one Vector(12) field:
    map k of dims (w_k, h_k) in components 3k..3k+2 of texels [0, w_k) × [0, h_k). Maps of equal size (the
    fit writes them so) then share cache lines: a pixel's bilinear taps touch 4 texels instead of 16
    scattered over four fields (the textures are minified on screen, so every tap is a cache miss)."""

    def __init__(self):
        self.field = None
        self.dims = (1, 1) * 4

    def upload(self, imgs):
        """Pack the four maps (numpy (H, W, 1 or 3), image rows top down) into the field; grey maps are
        repeated to three channels."""
        arrs = []
        for img in imgs:
            a = to_field_layout(img)
            if a.shape[2] == 1:
                a = np.repeat(a, 3, axis=2)
            arrs.append(a[..., :3])
        w = max(a.shape[0] for a in arrs)
        h = max(a.shape[1] for a in arrs)
        if self.field is None or self.field.shape[0] < w or self.field.shape[1] < h:
            cw, ch = (w, h) if self.field is None else (max(w, self.field.shape[0]), max(h, self.field.shape[1]))
            self.field = ti.Vector.field(12, ti.f32, shape=(cw, ch))
        full = np.zeros(self.field.shape + (12,), np.float32)
        for k, a in enumerate(arrs):
            full[:a.shape[0], :a.shape[1], 3 * k:3 * k + 3] = a
        self.field.from_numpy(full)
        self.dims = tuple(d for a in arrs for d in a.shape[:2])
        return self

    def same_dims(self):
        """True if all four maps have one size (then the shader takes one bilinear footprint for all four)."""
        return len(set(zip(self.dims[0::2], self.dims[1::2]))) == 1
