"""The frame's constants: camera basis, material, settings, the drawn size, in one f32 field.

The per-frame values reach the kernels (`shading.shade`, `classify.classify`, `tiles.build_light_boxes`) in a 1-D
field filled from `pack_constants` by one launch a frame, not as kernel arguments: Taichi spends Python time
setting each vector argument, which made every `shade` launch cost a fixed time whatever the image size (the fixed cost of a
frame at a small render scale). Integers in it are exact (< 2^24). Kernels read them by plain indexing at the offsets
in OFFSET (a helper function per constant made `shade`'s front end several times slower at start-up); `camera` reads the eight
values that place a pixel's ray, for the kernels that need only those.
"""
import numpy as np
import taichi as ti

vec3 = ti.math.vec3

CONSTANTS = (("td", 8), ("eye", 3), ("right", 3), ("up", 3), ("fwd", 3), ("sx", 1), ("sy", 1),
             ("ambient", 3), ("zenith", 3), ("horizon", 3), ("mat_k", 4), ("uv_scale", 1), ("use_nmap", 1),
             ("shadows_on", 1), ("pcf_radius", 1), ("bias_c", 1), ("bias_s", 1),
             ("sky_reflect", 1), ("out_mode", 1), ("far", 1), ("W", 1), ("H", 1),
             ("ground_amb", 3), ("translucency", 1), ("bias_n", 1))
OFFSET = {}
_n = 0
for _name, _size in CONSTANTS:
    OFFSET[_name] = _n
    _n += _size
N_CONSTANTS = _n


def pack_constants(values):
    """The values of CONSTANTS, in its order (numbers or sequences of its sizes) -> one f32 array, the content
    of the constants field."""
    flat = []
    for (name, size), v in zip(CONSTANTS, values, strict=True):
        a = np.asarray(v, np.float64).ravel()
        if a.size != size:
            raise ValueError(f"shade constant {name}: {a.size} values, expected {size}")
        flat.append(a)
    return np.concatenate(flat).astype(np.float32)


@ti.func
def camera(cst: ti.template()):
    """(eye, right, up, fwd, sx, sy, W, H) from the constants field: the pixel-ray frame (W, H: the size drawn)."""
    eye = vec3(cst[OFFSET["eye"]], cst[OFFSET["eye"] + 1], cst[OFFSET["eye"] + 2])
    right = vec3(cst[OFFSET["right"]], cst[OFFSET["right"] + 1], cst[OFFSET["right"] + 2])
    up = vec3(cst[OFFSET["up"]], cst[OFFSET["up"] + 1], cst[OFFSET["up"] + 2])
    fwd = vec3(cst[OFFSET["fwd"]], cst[OFFSET["fwd"] + 1], cst[OFFSET["fwd"] + 2])
    W = ti.cast(cst[OFFSET["W"]], ti.i32)
    H = ti.cast(cst[OFFSET["H"]], ti.i32)
    return eye, right, up, fwd, cst[OFFSET["sx"]], cst[OFFSET["sy"]], W, H
