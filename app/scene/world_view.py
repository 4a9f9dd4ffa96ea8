"""The simulator's colliders as the renderer's static meshes, and the world bound to a renderer.

The renderer knows nothing of the simulator: it draws `render.mesh.MeshData` and a cloth given as
fields (`render.cloth_fields.ClothFields`). This module is the glue between the two.
"""
from clothlab.render import mesh as M
from clothlab.render.cloth_fields import ClothFields
from clothlab.sim import colliders as C


def collider_meshes(colliders):
    """Static meshes for the simulator's colliders (sim/colliders.py); a ground plane if there is no terrain."""
    out = []
    for c in colliders:
        if isinstance(c, C.Sphere):
            out.append(M.uv_sphere(c.center, c.radius))
        elif isinstance(c, C.Terrain):
            out.append(M.terrain_mesh(c.heights, c.model))
        elif isinstance(c, C.Box):
            out.append(M.box_mesh(c.lo, c.hi))
        elif isinstance(c, C.Cylinder):
            out.append(M.cylinder_mesh(c.center, c.radius, c.height))
        elif isinstance(c, C.Plane):
            out.append(M.ground_plane(c.y))
    if not any(isinstance(c, (C.Plane, C.Terrain)) for c in colliders):
        out.append(M.ground_plane(-0.001 + min([0.0] + [m.pos[:, 1].min() for m in out])))
    return out


def cloth_fields(cloth) -> ClothFields:
    """The fields of a `sim.cloth.Cloth` that the renderer reads (bound by reference: no copy per frame)."""
    return ClothFields(cloth.x, cloth.quad_alive, cloth.hole_mask)


def bind_world(renderer, world):
    """Draw `world`: its colliders as static meshes, its cloth by reference."""
    renderer.set_meshes(collider_meshes(world.colliders), cloth=cloth_fields(world.cloth))
