"""Chapter 2 (rendering): lighting terms, normal mapping, shadow mapping, holes, the kinds of light."""
import dataclasses

from clothlab.app.figures.common import Figure


def fig_2_7(fm):
    """Ambient only -> + diffuse -> + specular: the three terms of eq. 2.10 on the sphere and the cloth."""
    from clothlab.app.scene.world_view import bind_world, cloth_fields, collider_meshes
    from clothlab.render import mesh as M

    sb = fm.settled_drape()
    r = sb.renderer
    meshes = collider_meshes(sb.world.colliders)
    cloth_s = M.Surface((0.8, 0.8, 0.8), 1.0, 1.0, 1.0, 32.0, textured=True, masked=True, two_sided=True)
    mat = r.material
    panels = []
    for label, kd, ks, name in (("ambient I_A K_A T", 0.0, 0.0, "fig2_7_ambient.png"),
                                ("+ diffuse I_D K_D T (eq. 2.5)", 1.0, 0.0, "fig2_7_diffuse.png"),
                                ("+ specular I_S K_S (eq. 2.8-2.9)", 1.0, 1.0, "fig2_7_specular.png")):
        ms = [dataclasses.replace(m, surface=dataclasses.replace(m.surface, kd=m.surface.kd * kd,
                                                                 ks=m.surface.ks * ks)) for m in meshes]
        r.set_meshes(ms, cloth=cloth_fields(sb.world.cloth), cloth_surface=cloth_s)
        r.set_material(dataclasses.replace(mat, k_diffuse=mat.k_diffuse * kd, k_specular=mat.k_specular * ks))
        panels.append((label, fm.shot(sb, name, label.split(" (")[0])))
    r.set_material(mat)
    bind_world(r, sb.world)
    return Figure("2.7", "Lighting terms", "The cloth draped over the sphere lit per pixel, adding the terms of "
                  "eq. 2.10 P = (I_A K_A + I_D K_D a) ⊗ T + I_S K_S a one at a time: ambient only, plus the "
                  "diffuse term max(n·l, 0) (eq. 2.5), plus the Blinn-Phong highlight max(n·h, 0)^n with "
                  "h = (l + v)/|l + v| (eq. 2.8-2.9).", panels)


def fig_2_9(fm):
    wool = fm.wool_fit()
    sb = fm.settled_drape(wool, camera=fm.close_camera())
    panels = []
    for hour in (9.5, 15.5):
        for nm in (False, True):
            name = f"fig2_9_{'normal' if nm else 'texture'}_{int(hour)}h.png"
            label = f"{'normal mapping' if nm else 'texture only'}, sun at {hour:g} h"
            panels.append((label, fm.shot(sb, name, label, normal_map=nm, time_of_day=hour, light="sun")))
    return Figure("2.9", "Texture mapping vs normal mapping",
                  "The fitted wool material on the draped cloth, texture only (left of each pair) and with "
                  "tangent-space normal mapping (eq. 2.11 n = 2T/255 − 1, frame t, b = n × t, n of eq. 2.12-2.13), "
                  "for two sun positions: with normal mapping the knit relief changes as the light moves, "
                  "the plain texture does not.", panels)


def fig_2_12(fm):
    sb = fm.settled_drape()
    panels = [("no shadows", fm.shot(sb, "fig2_12_off.png", "no shadows", shadows=False, time_of_day=10.0,
                                     light="sun")),
              ("shadow map, 1 tap", fm.shot(sb, "fig2_12_pcf1.png", "shadow map, 1 tap", shadows=True, pcf=1)),
              ("shadow map, PCF 16-tap Poisson", fm.shot(sb, "fig2_12_pcf16.png", "PCF, 16 taps", shadows=True,
                                                         pcf=16))]
    return Figure("2.12", "Shadow mapping", "Without and with shadow mapping (fig. 2.11: two passes, depth from the sun's "
                  "orthographic camera, then each pixel's light-space depth compared with it, slope-scaled bias). "
                  "The cloth shadows the ground and the sphere and itself in its folds (self-shadowing); "
                  "percentage-closer filtering blends 16 shadow-map taps for soft edges.", panels)


def front_light(scene, settings):
    """A high sun from the camera's side: the hanging scenes face +z (the day-night sun always stands at -z).
    It is steep enough that the cloth's shadow falls on the ground just behind the cloth."""
    from clothlab.render.lights import DirectionalLight, LightRig

    return LightRig([DirectionalLight((-0.6, -1.0, -0.3), (1.0, 0.97, 0.92), 1.0)], (0.22, 0.23, 0.26))


def above_camera():
    """Looking down on the hanging cloth and the ground behind it, where its shadow lies."""
    from clothlab.render.camera import Camera

    return Camera((0.6, 3.2, 3.4), (0.0, 0.9, -0.4), fov_deg=45.0)


def fig_2_14(fm):
    sb = fm.sandbox("tear", "plain", lights_fn=front_light, camera=above_camera(), tear_threshold=0.0)
    sb.advance(int(0.8 * sb.rate))
    sb.set("holes", False)
    sb.world.reset()
    sb.advance(int(0.8 * sb.rate))
    off = fm.shot(sb, "fig2_14_no_holes.png", "without holes")
    sb.set("holes", True)
    sb.world.reset()
    sb.advance(int(0.8 * sb.rate))
    on = fm.shot(sb, "fig2_14_holes.png", "with the hole mask")
    panels = [("without holes", off), ("with the hole mask", on)]
    mask = getattr(sb.scene.cloth, "mask", None)
    if mask:
        from PIL import Image

        Image.open(mask).convert("RGB").resize((fm.sz.height, fm.sz.height)).save(fm.out / "fig2_14_mask.png")
        panels.append(("the mask texture (white = cloth)", "fig2_14_mask.png"))
    return Figure("2.14", "Holes from a mask texture", "The hanging cloth without and with the hole mask (thesis fig. 2.14): particles "
                  "in black texels leave the simulation (their links and collisions are skipped), and the renderer "
                  "alpha-tests the mask per pixel in the camera pass and in the shadow pass, so the holes show "
                  "what is behind them, and the cloth's shadow on the ground behind it (a high sun from the "
                  "camera's side, seen from above) has the holes' light spots in it.", panels)


def fig_2_3(fm):
    from clothlab.render.lights import DirectionalLight, LightRig, PointLight, SpotLight

    amb = (0.06, 0.06, 0.07)
    rigs = {
        "directional (sun)": LightRig([DirectionalLight((-0.4, -1.0, -0.5), (1.0, 0.97, 0.9), 1.0)], amb),
        "point, a = 1 − d/r (eq. 2.4)": LightRig([PointLight((0.5, 1.6, 0.9), (1.0, 0.8, 0.55), 1.6,
                                                             radius=2.5)], amb),
        "spot, inner/outer cone": LightRig([SpotLight((0.0, 2.6, 1.2), (0.0, -1.0, -0.55), 12.0, 22.0,
                                                      (1.0, 1.0, 0.95), 1.8)], amb),
    }
    sb = fm.settled_drape()
    panels = []
    for k, (label, rig) in enumerate(rigs.items()):
        sb.use_lights(lambda scene, settings, rig=rig: rig)
        panels.append((label, fm.shot(sb, f"fig2_3_{['sun', 'point', 'spot'][k]}.png", label.split(",")[0],
                                      shadows=True)))
    return Figure("2.3", "The three kinds of light", "The same draped cloth lit by a directional light (parallel "
                  "rays, attenuation 1), a point light with the radius attenuation a = 1 − d/r of eq. 2.4 (the "
                  "thesis's lantern) and a spot light whose intensity falls off smoothly between the inner and "
                  "the outer cone; each casts shadows (orthographic, cube-map and perspective shadow maps).", panels)


FIGURES = (fig_2_7, fig_2_9, fig_2_12, fig_2_14, fig_2_3)
