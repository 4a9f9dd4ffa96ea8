"""Anti-aliasing inside the cloth (render/antialias.py): where the cloth folds over itself and at the rims of
its holes, the coverage samples take the edge error against a 4×4 supersampled frame to at most half of one
sample per pixel, as they do at the objects' silhouettes (tests/test_render_look.py)."""
import numpy as np
import pytest

from render_testutil import get_renderer

W, H = 320, 180


def _world(name, res, steps, fold=False):
    from clothlab.app.scene.scene_file import load_scene
    from clothlab.app.scene.scene_render import camera_for, lights_for, settings_for_scene
    from clothlab.sim.world import World

    scene = load_scene(name, res=res)
    world = World(scene)
    world.advance(steps)
    if fold:
        # the lower 35 % of the hanging cloth folded up in front of the rest, 10 cm nearer the camera: its upper
        # edge and its holes show the cloth behind
        x = world.cloth.x.to_numpy()
        y = x[..., 1]
        yf = y.min() + 0.35 * (y.max() - y.min())
        low = y < yf
        x[..., 1] = np.where(low, 2 * yf - y, y)
        x[..., 2] = np.where(low, x[..., 2] + 0.1, x[..., 2])
        world.cloth.x.from_numpy(x)
    st = settings_for_scene(scene)
    st.light = "sun"
    return world, camera_for(scene, st), lights_for(scene, st)


def _image_order(a):
    """A renderer field's [x, y] (y up) array of the drawn size as (h, w) rows from the top."""
    return np.asarray(a).transpose(1, 0, *range(2, a.ndim))[::-1]


def edge_errors(name, res, steps, kind, fold=False):
    """Mean |image − reference| over the 4×4 blocks of the reference that a `kind` edge crosses, with the
    anti-aliasing off and on. The reference is the renderer's own frame at 4× the size, box-filtered. kind
    "fold": two neighbouring samples both show the cloth with depths more than 1 % apart (the cloth in front
    of itself); "cloth": the cloth next to anything else, or such a fold (the rims of holes, the outline)."""
    from clothlab.app.scene.world_view import bind_world

    world, cam, rig = _world(name, res, steps, fold)
    r4 = get_renderer(4 * W, 4 * H, shadow_size=512, pcf=1, light="sun", antialias="off")
    bind_world(r4, world)
    r4.render(cam, rig)
    ref = r4.pixels().reshape(H, 4, W, 4, 3).mean((1, 3))
    ids = _image_order(r4.vis.id.to_numpy())
    dep = _image_order(r4.vis.depth.to_numpy()).view(np.float32)
    cloth = ids < r4.geom.n_cloth_tris
    masks = []
    for ax in (0, 1):
        a, b = [np.take(m, range(m.shape[ax] - 1), ax) for m in (cloth, dep)], \
               [np.take(m, range(1, m.shape[ax]), ax) for m in (cloth, dep)]
        fold = a[0] & b[0] & (np.abs(a[1] - b[1]) > 0.01 * np.minimum(a[1], b[1]))
        j = fold if kind == "fold" else fold | (a[0] != b[0])
        if ax == 0:
            j[3::4] = False                       # pairs inside one 4×4 block only
        else:
            j[:, 3::4] = False
        full = np.zeros(cloth.shape, bool)
        full[tuple(slice(0, -1) if k == ax else slice(None) for k in (0, 1))] |= j
        masks.append(full)
    edge = (masks[0] | masks[1]).reshape(H, 4, W, 4).any((1, 3))
    err = {}
    for aa in ("off", "edges"):
        r = get_renderer(W, H, shadow_size=512, pcf=1, light="sun", antialias=aa)
        bind_world(r, world)
        r.render(cam, rig)
        err[aa] = float(np.abs(r.pixels() - ref).mean(-1)[edge].mean())
    return err, int(edge.sum())


@pytest.mark.parametrize("kind,fold", [("fold", True), ("cloth", False)])
def test_antialiasing_halves_the_edge_error_at_folds_and_holes(kind, fold):
    """The tear scene's cloth with its holes (32², the mask of assets/masks/holes.png) hanging at rest: the rims
    of the holes against the ground and the sky ("cloth"); and with its lower part folded up in front of it, the
    folded layer's edge and its holes' rims over the cloth behind ("fold")."""
    err, n = edge_errors("tear", 32, 0, kind, fold)
    print(kind, n, err)
    assert n > 100                                    # the scene has such edges
    assert err["off"] > 0.01                          # and they are jagged without the filter
    assert err["edges"] <= 0.5 * err["off"], err
