"""Chapter 3 (simulation): wind and colliders, the drape over time, stiffness from the neighbour pattern."""
from clothlab.app.figures.common import Figure


def fig_3_6(fm):
    sb = fm.sandbox("wind")
    sb.advance(int(2.0 * sb.rate))
    a = fm.shot(sb, "fig3_6_wind.png", "wind against the sphere", time_of_day=15.0, light="all")
    sb2 = fm.sandbox("terrain")
    sb2.advance(int(2.5 * sb2.rate))
    b = fm.shot(sb2, "fig3_6_terrain.png", "sphere + terrain")
    return Figure("3.6", "Wind and colliders", "Left: the top edge held, wind w_i = s (n_i·r) n_i (eq. 3.5) pushes "
                  "the cloth against the sphere, which it cannot enter (projection, eq. 3.7). Right: the cloth "
                  "dropped on the sphere lying on the height-map terrain: particles below the bilinear terrain "
                  "height are lifted onto it.", [("wind against the sphere", a), ("sphere + terrain", b)])


def fig_3_7(fm):
    sb = fm.sandbox("drape")
    panels, t = [], 0.0
    for t_next in (0.0, 0.3, 0.6, 1.0, 2.0):
        sb.advance(int(round((t_next - t) * sb.rate)))
        t = t_next
        panels.append((f"t = {t:g} s", fm.shot(sb, f"fig3_7_{int(t * 10):02d}.png", f"t = {t:g} s", time_of_day=15.0,
                                               light="all")))
    return Figure("3.7", "Cloth dropped over a sphere", "The drape scene as a sequence: Verlet integration "
                  "x' = x + (x − x*)·0.99 + a Δt² (eq. 3.14) with one-pass Jakobsen distance constraints "
                  "(eq. 3.3-3.4) and sphere projection (eq. 3.7); the cloth settles into folds with bulges at "
                  "the edges, without wind.", panels)


def fig_3_8(fm):
    panels = []
    for ring in (False, True):
        for k in (2, 4, 6):
            sb = fm.settled_drape(bend_distance=k, extra_ring=ring)
            label = f"bend distance {k}{' + extra ring' if ring else ''}"
            panels.append((label, fm.shot(sb, f"fig3_8_k{k}{'_ring' if ring else ''}.png", label)))
    return Figure("3.8", "Stiffness from the neighbour pattern", "The same drape with the 4 bend links at grid "
                  "distance 2, 4 and 6 (the first three pictures) and the same three with the extra ring of 4 "
                  "further links (the last three, fig. 3.4/3.8); each picture is labelled: longer and more links "
                  "make the cloth stiffer, so it folds less.", panels)


FIGURES = (fig_3_6, fig_3_7, fig_3_8)
