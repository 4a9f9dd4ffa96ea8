"""How the fit's block kernels step their loops: the one place that tells LLVM how to vectorise them.

Taichi scalarises the 8-wide vectors of a texel block (fit.lstsq's layout) and leaves vectorisation to LLVM; the
intended code is SLP across the eight lanes, every sample one step of a scalar loop. Two ways LLVM goes elsewhere:
- A loop over samples with a trip count it can compute (`for k in range(n)`, or a `while` stepping k + 1) is taken
  by the loop vectoriser, which vectorises over k on top of the lanes: every 8-wide load becomes strided gathers.
  `next_index` steps `(k + 1) & opaque`, with opaque = OPAQUE passed as a kernel argument: the same index for every
  k < 2^31 - 1, but LLVM cannot prove that, so the loop has no computable trip count and stays a loop over k.
  (A table of k + 1, `k = step[k]`, hides the trip count too, no faster; fit.lstsq's `k = nxt[k]` does it as a
  side effect of skipping the samples that do not enter the fit.)
- A closed form written as straight-line code before per-texel stores is vectorised across the three colour
  channels instead of the lanes. Inside a loop that runs once (`while it < once_bound(one, steer)`, `one` = 1 a
  kernel argument, `it = once_next(it, opaque, steer)`) its loop-carried values are what SLP vectorises lane-wise.
`steer` (a template argument of every kernel using these) selects the idioms at compile time: STEER (the default,
BTFFit.steer) has both, PLAIN neither (what the loops would be without them); `clothlab bench fit --only loops`
times each against the plain loop in one run (docs/performance.md).
"""
import taichi as ti

OPAQUE = 0x7FFFFFFF     # k & OPAQUE == k for every index; a kernel argument, so the compiler cannot know it
INDEX = 1               # sample loops step with next_index's opaque mask
ONCE = 2                # closed forms run in a one-trip loop of opaque bound
STEER = INDEX | ONCE
PLAIN = 0


@ti.func
def next_index(k, opaque, steer: ti.template()):
    """The sample after k: k + 1, computed as (k + 1) & opaque where steer has INDEX (module doc)."""
    nxt = k + 1
    if ti.static(steer & INDEX):
        nxt = (k + 1) & opaque
    return nxt


@ti.func
def once_bound(one, steer: ti.template()):
    """The bound of a loop that runs once: `one` (1, a kernel argument) where steer has ONCE, else the literal 1."""
    b = 1
    if ti.static(steer & ONCE):
        b = one
    return b


@ti.func
def once_next(it, opaque, steer: ti.template()):
    """The counter of a one-trip loop after its trip: (it + 1) & opaque where steer has ONCE, else it + 1."""
    nxt = it + 1
    if ti.static(steer & ONCE):
        nxt = (it + 1) & opaque
    return nxt
