"""Hold N fps (app/window/hold_fps.py): the render-scale controller on synthetic frame-time sequences.

A frame is modelled as other + r0 + c·s² ms (simulation and present fixed, the render growing with the
pixels drawn), with seeded noise; the controller sees only the measured frame and render times."""
import random

import pytest

from clothlab.app.window.hold_fps import LEVELS, HoldFps


def frames(ctl, n, other, r0, c, moving=True, noise=0.0, rng=None):
    """Drive `ctl` for n frames; returns the scales used and the frame times measured."""
    rng = rng or random.Random(0)
    used, ms = [], []
    for _ in range(n):
        s = ctl.before_frame(moving)
        f = 1.0 + noise * (2 * rng.random() - 1)
        render = (r0 + c * s * s) * f
        frame = other * f + render
        ctl.after_frame(frame, render)
        used.append(s)
        ms.append(frame)
    return used, ms


def best_level(target, other, r0, c, smin=0.25):
    """The largest level whose noiseless frame fits the target (smin if none does)."""
    ok = [x for x in LEVELS if x >= smin and other + r0 + c * x * x <= target]
    return ok[-1] if ok else smin


@pytest.mark.parametrize("other,r0,c", [(20.0, 3.0, 60.0), (10.0, 2.0, 30.0), (28.0, 1.0, 80.0)])
def test_converges_to_the_largest_scale_that_holds_the_rate(other, r0, c):
    ctl = HoldFps(30)
    used, ms = frames(ctl, 60, other, r0, c)
    tail = used[-20:]
    assert len(set(tail)) == 1, tail                       # settled on one level
    want = best_level(ctl.target_ms, other, r0, c)
    # the model ignores the fixed part of the render (r0), so it may settle one level below the best
    assert tail[0] in (want, LEVELS[max(LEVELS.index(want) - 1, 0)]), (tail[0], want)
    if tail[0] > ctl.smin:
        assert ms[-1] <= ctl.target_ms * (1 + ctl.band)
    first_change = next(i for i, s in enumerate(used) if s != 1.0)
    assert first_change <= 2                                # a slow moving frame acts at once


def test_never_leaves_the_range_under_noise_and_impossible_targets():
    rng = random.Random(3)
    for fps, other in ((30, 5.0), (30, 50.0), (120, 20.0), (5, 1.0)):
        ctl = HoldFps(fps, smin=0.375)
        used, _ = frames(ctl, 200, other, 2.0, 90.0, noise=0.3, rng=rng)
        assert all(ctl.smin <= s <= 1.0 for s in used)
        assert set(used) <= set(LEVELS)
    # the presentation alone exceeds the target: the smallest scale, never below it
    ctl = HoldFps(60, smin=0.25)
    used, _ = frames(ctl, 30, 40.0, 2.0, 60.0)
    assert used[-1] == 0.25
    # a cheap frame: full scale throughout
    ctl = HoldFps(30)
    used, _ = frames(ctl, 30, 5.0, 1.0, 10.0)
    assert set(used) == {1.0}


def test_hysteresis_keeps_the_scale_under_noise():
    """±15 % noise around a level that fits: few changes, not one every frame."""
    ctl = HoldFps(30)
    used, _ = frames(ctl, 300, 20.0, 2.0, 40.0, noise=0.15, rng=random.Random(7))
    changes = sum(a != b for a, b in zip(used, used[1:]))
    assert changes <= 12, changes


def test_back_to_full_scale_when_still_and_resumes_at_the_moving_scale():
    ctl = HoldFps(30, settle=4)
    used, _ = frames(ctl, 40, 20.0, 2.0, 60.0)
    s_move = used[-1]
    assert s_move < 1.0
    still, _ = frames(ctl, 10, 20.0, 2.0, 60.0, moving=False)
    assert still[:3] == [s_move] * 3              # a pause of a few frames (a polled mouse) keeps the scale
    assert still[3:] == [1.0] * 7                 # then the still image is drawn at full scale (exact)
    assert ctl.moving_scale == s_move             # still frames teach the moving model nothing
    again, _ = frames(ctl, 1, 20.0, 2.0, 60.0)
    assert again == [s_move]                      # motion resumes at the scale that held the rate


def test_rejects_bad_parameters():
    with pytest.raises(ValueError):
        HoldFps(0)
    with pytest.raises(ValueError):
        HoldFps(30, smin=0.0)
