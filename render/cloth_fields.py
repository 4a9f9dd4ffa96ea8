"""The cloth as the renderer reads it: Taichi fields, bound by reference (no numpy round trip per frame).

Whoever owns the cloth (the simulator, a test, a notebook) hands these over; the renderer only reads them.
"""
from dataclasses import dataclass


@dataclass
class ClothFields:
    """x: Vector(3) f32 field (nx, ny), particle positions (u along i, v along j; uv = (i/(nx-1), j/(ny-1))).
    quad_alive: i32 field (nx-1, ny-1), 1 where the quad with corner (i, j) is drawn (holes, tears: 0).
    hole_mask: f32 field (W, H) of the mask texture [col, row-from-bottom], 1 = cloth, or None (no alpha test)."""
    x: object
    quad_alive: object
    hole_mask: object = None
