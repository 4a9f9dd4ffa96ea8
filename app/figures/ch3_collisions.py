"""Collisions by projection (docs/theory.md eq. 3.7), measured on the settled cloth: on a sphere, on a sphere
lying on a terrain, on a box.

Not a figure of the thesis (key 3.D): each picture marks the particles in contact (those the projection holds
at the collider's surface plus the tolerance) in yellow, and the chart is the histogram of every particle's
clearance, its distance to the nearest collider surface, with the tolerance marked. The quad centres' clearance
says what the projection of particles leaves between them: a face of the mesh can cut into a curved collider
by up to s²/(8R) (spacing s, radius R) and past a box's edge.
"""
import dataclasses

import numpy as np

from clothlab.app.figures.common import Figure, draw_label

CONTACT_MM = 1.0          # a particle within this of the tolerance shell is "in contact"
SETTLE_S = {"sphere": 2.0, "sphere + terrain": 2.5, "box": 2.0}
MARK = (255, 225, 0)      # the contact particles' colour in the pictures (yellow: the plain cloth is red)


def box_scene(res):
    """The drape scene with a box (a table 0.9 m high, 0.9 m square) instead of its sphere."""
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.colliders import Box, Sphere

    scene = load_scene("drape", res=res)
    colliders = [c for c in scene.colliders if not isinstance(c, Sphere)] + [Box((-0.45, 0.0, -0.45),
                                                                                (0.45, 0.9, 0.45))]
    return dataclasses.replace(scene, name="drape-box", colliders=colliders)


def clearance(points, colliders):
    """Distance (m) of each point (N, 3) to the nearest collider surface, negative inside one (numpy, vectorized
    over the points; the terrain's is the vertical distance to its bilinear surface)."""
    from clothlab.sim.colliders import Box, Cylinder, Plane, Sphere, Terrain

    p = np.asarray(points, np.float64).reshape(-1, 3)
    best = np.full(len(p), np.inf)
    for c in colliders:
        if isinstance(c, Sphere):
            d = np.linalg.norm(p - np.asarray(c.center), axis=1) - c.radius
        elif isinstance(c, Plane):
            d = p[:, 1] - c.y
        elif isinstance(c, Box):
            lo, hi = np.asarray(c.lo, float), np.asarray(c.hi, float)
            out = np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=1)
            inside = np.minimum(p - lo, hi - p).min(axis=1)
            d = np.where(inside > 0, -inside, out)
        elif isinstance(c, Terrain):
            surf, _ = c.surface_y(p)
            d = np.where(np.isfinite(surf), p[:, 1] - surf, np.inf)
        elif isinstance(c, Cylinder):
            b = np.asarray(c.center, float)
            radial = np.linalg.norm((p - b)[:, [0, 2]], axis=1) - c.radius
            axial = np.maximum(b[1] - p[:, 1], p[:, 1] - b[1] - c.height)
            d = np.where((radial < 0) & (axial < 0), np.maximum(radial, axial),
                         np.hypot(np.maximum(radial, 0), np.maximum(axial, 0)))
        else:
            continue
        best = np.minimum(best, d)
    return best


def mark_contacts(path, camera, points, contact):
    """Draw the contact particles into the PNG at `path` as 3×3 yellow dots (numpy, all at once)."""
    from PIL import Image

    img = np.asarray(Image.open(path).convert("RGB")).copy()
    h, w = img.shape[:2]
    q = np.c_[points[contact], np.ones(int(contact.sum()))] @ camera.view_proj(w / h).T
    ok = q[:, 3] > 1e-6
    ndc = q[ok, :2] / q[ok, 3:4]
    col = np.floor((ndc[:, 0] + 1) / 2 * w).astype(int)
    row = h - 1 - np.floor((ndc[:, 1] + 1) / 2 * h).astype(int)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            r, c = np.clip(row + dy, 0, h - 1), np.clip(col + dx, 0, w - 1)
            img[r, c] = MARK
    Image.fromarray(img).save(path)


def fig_3_collisions(fm, settle=SETTLE_S):
    """The cloth settled on each collider set: the pictures with the contacts marked, the clearance histogram."""
    panels, data = [], {}
    clear = {}
    for name, seconds in settle.items():
        if name == "box":
            sb = fm.sandbox("drape-box", scene=box_scene(fm.sz.res))
        else:
            sb = fm.sandbox("drape" if name == "sphere" else "terrain")
        sb.advance(int(round(seconds * sb.rate)))
        w = sb.world
        tol = float(w.params.collision_tolerance)
        x = w.cloth.x.to_numpy().astype(np.float64)
        d = clearance(x, w.colliders)
        quads = 0.25 * (x[:-1, :-1] + x[1:, :-1] + x[:-1, 1:] + x[1:, 1:])
        dq = clearance(quads, w.colliders)
        contact = (d < tol + CONTACT_MM * 1e-3).reshape(x.shape[:2])
        tag = name.replace(" + ", "_")
        label = f"{name}: {int(contact.sum())} particles in contact"
        file = fm.shot(sb, f"fig3_collisions_{tag}.png", None, light="sun", time_of_day=15.0)
        mark_contacts(fm.out / file, sb.camera, x.reshape(-1, 3), contact.ravel())
        draw_label(fm.out / file, label)
        panels.append((label, file))
        clear[name] = d
        data[name] = {"tolerance_m": tol, "contact_particles": int(contact.sum()), "particles": int(d.size),
                      "min_particle_clearance_m": float(d.min()), "min_quad_centre_clearance_m": float(dq.min()),
                      "rest_spacing_m": float(w.cloth.rest_spacing)}
    tol_mm = 1e3 * next(iter(data.values()))["tolerance_m"]

    def draw(fig, a):
        bins = np.arange(-0.25, 30.5, 0.5)           # 0.5 mm wide, centred on whole and half millimetres
        for name, d in clear.items():
            a.hist(np.clip(1e3 * d, 0.0, 30.0), bins=bins, histtype="step", lw=1.5,
                   label=f"{name} ({data[name]['contact_particles']} in contact)")
        a.axvline(tol_mm, color="0.3", ls="--", label=f"tolerance {tol_mm:g} mm (eq. 3.7)")
        a.set_yscale("log")
        a.set_xlabel("particle clearance to the nearest collider (mm; 30 = 30 or more)")
        a.set_ylabel("particles")
        a.set_title("settled cloth: contacts sit on the tolerance shell", fontsize=9)
        a.legend(fontsize=7)

    chart = fm.chart("fig3_collisions_clearance.png", draw)
    return Figure("3.D", "Collisions by projection: contacts and clearance",
                  "The cloth settled on a sphere (the drape scene), on a sphere lying on the height-map terrain and "
                  "on a box; the yellow dots are the particles in contact, those the projection (eq. 3.7: a "
                  f"penetrating particle moves to the nearest surface point plus the {tol_mm:g} mm tolerance) holds "
                  f"within {CONTACT_MM:g} mm of that shell. The chart counts every particle's clearance to the "
                  "nearest collider (log scale): the contacts pile up at the tolerance and "
                  + ("none is inside. " if all(v["min_particle_clearance_m"] >= 0 for v in data.values()) else
                     "some are inside. ") + quad_sentence(data),
                  panels + [("clearance histogram", chart)], data=data)


def drape_sphere_radius():
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.sim.colliders import Sphere

    return next(c.radius for c in load_scene("drape").colliders if isinstance(c, Sphere))


def sphere_quad_clearance(tol, spacing, radius=None):
    """Clearance (m) of the centre of a quad whose four corners lie on the sphere's tolerance shell: the shell's
    radius R + tol less the sag of half the quad's diagonal s √2 / 2 under the curve, (s √2 / 2)² / (2 (R + tol))."""
    rt = (drape_sphere_radius() if radius is None else radius) + tol
    return tol - (spacing * np.sqrt(2) / 2) ** 2 / (2 * rt)


def quad_sentence(data):
    """What the quad centres' clearance says, from the measured numbers: the projection holds particles only."""
    parts = []
    for name, v in data.items():
        q = 1e3 * v["min_quad_centre_clearance_m"]
        parts.append(f"{name} {q:.1f} mm" + (" (the face cuts into it)" if q < 0 else ""))
    sph = data.get("sphere")
    extra = ""
    if sph is not None:
        pred = 1e3 * sphere_quad_clearance(sph["tolerance_m"], sph["rest_spacing_m"])
        extra = (f"; on the sphere, the tolerance less the sag of a quad's diagonal under the curve, "
                 f"tol − (s √2 / 2)² / (2 (R + tol)) = {pred:.1f} mm, predicts it"
                 + (" (the faces stay out)" if pred > 0 else " (the faces cut in: the spacing is too coarse)"))
    return ("The projection acts on particles only; between them the quad centres come as close as: "
            + ", ".join(parts) + extra + ".")


FIGURES = (fig_3_collisions,)
