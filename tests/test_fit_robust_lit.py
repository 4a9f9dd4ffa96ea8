"""Robust never worse than least squares where least squares is right: exact Lambertian data whose shadowed samples
are exactly 0 (dropped as clipped), texel by texel, binned by the number of lit samples (6..50 of 50)."""
import numpy as np
import pytest

from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.probe import angle_map_deg
from clothlab.fit.stack import Stack
from clothlab.fit.synth_objects import ObjectParams, hemisphere, render_object

BINS = ((6, 10), (10, 15), (15, 25), (25, 40), (40, 51))
SLACK_DEG = 0.2


def _stack(images, lights, name):
    th = np.degrees(np.arccos(lights[:, 2]))
    ph = np.degrees(np.arctan2(lights[:, 1], lights[:, 0])) % 360
    o = np.lexsort((ph, th))
    img = (np.rint(np.clip(images, 0, 1) * 65535) / 65535).astype(np.float32)       # 16 bit
    return Stack(img[o], lights[o], th[o], ph[o], (np.round(th[o] / 15) * 15).astype(int), source=name, kind="stack")


def bumps_hard_shadows(relief, N=48):
    """Bumps lit by 50 lights; a sample in (any part of) a cast shadow is exactly 0, every other one exact Lambert."""
    p = ObjectParams(peak=0.0, ambient=0.0, relief=relief)
    sh = render_object("bumps", N, 0, p)
    free = render_object("bumps", N, 0, ObjectParams(peak=0.0, ambient=0.0, relief=relief, shadows=False))
    lit = sh["images"].sum(-1) >= 0.999 * free["images"].sum(-1)
    return np.where(lit[..., None], free["images"], 0.0), sh["lights"], sh["normal_gt"]


def sphere_self_shadowed(N=64, max_theta=80.0):
    """A sphere filling the image up to tilt ~78 degrees: its own shape shadows it (attached shadows, exactly 0)."""
    y, x = np.mgrid[0:N, 0:N] + 0.5
    dx, dy = (x - N / 2) / (0.51 * N), -(y - N / 2) / (0.51 * N)
    r2 = np.minimum(dx * dx + dy * dy, np.sin(np.radians(78.0)) ** 2)
    n = np.stack([dx, dy, np.sqrt(1 - r2)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    L = hemisphere(50, max_theta)
    nl = np.maximum(np.einsum("hwc,sc->shw", n, L), 0.0)
    return nl[..., None] * np.array([0.6, 0.5, 0.4]), L, n.astype(np.float32)


def _binned(stack, gt, lit, method, ambient):
    res = fit_stack(stack, FitParams(method=method, compare=False, kmax=8, ambient=ambient), gt=gt)
    ang = angle_map_deg(res.normal, gt)
    out = {}
    for lo, hi in BINS:
        sel = (lit >= lo) & (lit < hi) & ~res.unusable
        if sel.sum() >= 20:
            a = ang[sel]
            out[(lo, hi)] = (a.mean(), np.median(a), np.percentile(a, 95))
    return out


@pytest.mark.parametrize("case, ambient", [("bumps4", "auto"), ("bumps6", "auto"), ("bumps6", "fit"),
                                           ("sphere", "auto"), ("sphere", "fit")])
def test_robust_within_0_2_degrees_of_least_squares_at_every_lit_count(case, ambient):
    if case == "sphere":
        images, lights, gt = sphere_self_shadowed()
    else:
        images, lights, gt = bumps_hard_shadows(float(case[5:]))
    stack = _stack(images, lights, case)
    lit = (stack.images.max(-1) > 0.5 / 255).sum(0)
    thesis = _binned(stack, gt, lit, "thesis", ambient)
    if case != "sphere":                  # few-lit texels are there (on the convex sphere at least about half lit)
        assert min(lo for lo, _ in thesis) == 6 and len(thesis) >= 4, thesis
    else:
        assert len(thesis) >= 2, thesis
    for method in ("robust", "trimmed"):
        other = _binned(stack, gt, lit, method, ambient)
        assert other.keys() == thesis.keys()
        for b, (m, med, p95) in other.items():
            tm, tmed, tp95 = thesis[b]
            assert m <= tm + SLACK_DEG and med <= tmed + SLACK_DEG and p95 <= tp95 + SLACK_DEG, (method, b, other[b],
                                                                                               thesis[b])


@pytest.mark.parametrize("offset", [0.0, 0.1])
def test_black_shadows_with_an_offset_on_the_lit_samples(offset):
    """The capture of the report: a sphere on black, the lit samples albedo (offset + n . l) (an ambient or a black
    level), the shadows exactly 0. Black samples everywhere once held the ambient at 0 and biased the trimmed fits
    by degrees where the thesis LS (which fits it over the unclipped samples) is exact; the check now measures the
    offset the lit samples carry and fits the ambient when there is one."""
    from clothlab.fit.synth_diligent import sphere_normals

    n, mask = sphere_normals(64, 64, 0.3)
    L = hemisphere(50, 75.0)
    nl = np.einsum("hwc,sc->shw", n, L)
    images = np.where(mask[None] & (nl > 0), 0.6 * (offset + nl), 0.0)[..., None] * np.array([1.0, 0.9, 0.8])
    stack = _stack(images, L, "offset")
    gt = np.where(mask[..., None], n, [0.0, 0.0, 1.0]).astype(np.float32)
    lit = (stack.images.max(-1) > 0.5 / 255).sum(0)
    thesis = _binned(stack, gt, lit, "thesis", "auto")
    for method in ("robust", "trimmed"):
        rep = fit_stack(stack, FitParams(method=method, compare=False, kmax=8), gt=gt).report
        assert rep["ambient"]["held_at_zero"] == (offset == 0.0), rep["ambient"]
        other = _binned(stack, gt, lit, method, "auto")
        for b, (m, med, p95) in other.items():
            tm, tmed, tp95 = thesis[b]
            assert m <= tm + SLACK_DEG and med <= tmed + SLACK_DEG and p95 <= tp95 + SLACK_DEG, (method, b, other[b],
                                                                                               thesis[b])
