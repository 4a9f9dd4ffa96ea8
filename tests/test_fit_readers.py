"""Input readers: Bonn zips (nested/flat) and folders, name variants, view selection, lights.json stacks."""
import zipfile

import numpy as np
import pytest

from clothlab.fit.loader import load_stack
from clothlab.fit.pipeline import FitParams, fit_stack
from clothlab.fit.probe import angular_error_deg
from clothlab.fit.synth import bonn_angles, params_for, write_bonn
from fit_data import bonn, extract, generic_stack


@pytest.fixture(scope="module")
def wool_zip(tmp_path_factory):
    return bonn(tmp_path_factory.mktemp("w"), "wool", N=16)[0]


def _same(a, b):
    np.testing.assert_array_equal(a.images, b.images)
    np.testing.assert_array_equal(a.lights, b.lights)
    np.testing.assert_array_equal(a.rings, b.rings)


def test_zip_and_unpacked_folder_give_identical_stacks(wool_zip, tmp_path):
    z, _ = load_stack(wool_zip)
    d, _ = load_stack(extract(wool_zip, tmp_path / "unpacked"))
    _same(z, d)
    assert z.samples == 81 and z.view == (0, 0)
    # sorted by (theta, phi); eq. 4.28 directions
    assert list(zip(z.theta, z.phi)) == [tuple(map(float, a)) for a in bonn_angles()]
    np.testing.assert_allclose(z.lights[1], [np.sin(np.radians(15)), 0, np.cos(np.radians(15))])


def test_nested_zip_is_read(wool_zip, tmp_path):
    outer = tmp_path / "download.zip"
    with zipfile.ZipFile(outer, "w") as zf:
        zf.write(wool_zip, f"data/{wool_zip.name}")
    _same(load_stack(outer)[0], load_stack(wool_zip)[0])


def test_space_and_underscore_names_identical(tmp_path):
    p = params_for("wool", views=((0, 0),))
    a = write_bonn(tmp_path / "space", "wool", N=16, params=p, sep=" ")
    b = write_bonn(tmp_path / "under", "wool", N=16, params=p, sep="_", flat=True)
    # a prefixed variant too: 'UBO_WOOL_00000_tl000_...'
    c = tmp_path / "prefixed.zip"
    with zipfile.ZipFile(b) as zi, zipfile.ZipFile(c, "w") as zo:
        for info in zi.infolist():
            zo.writestr("UBO_WOOL_" + info.filename, zi.read(info))
    with zipfile.ZipFile(a) as zf:
        assert " tl000 pl000 " in zf.namelist()[0]
    _same(load_stack(a)[0], load_stack(b)[0])
    _same(load_stack(a)[0], load_stack(c)[0])


def test_other_views_are_ignored_and_selectable(wool_zip, tmp_path):
    only_front = tmp_path / "front.zip"
    with zipfile.ZipFile(wool_zip) as zi, zipfile.ZipFile(only_front, "w") as zo:
        names = zi.namelist()
        assert any("tv015" in n for n in names)          # the synthetic zip has a second view
        for n in names:
            if "tv000 pv000" in n:
                zo.writestr(n, zi.read(n))
    _same(load_stack(wool_zip)[0], load_stack(only_front)[0])
    other, _ = load_stack(wool_zip, view=(15, 0))
    assert other.samples == 81 and other.view == (15, 0)
    assert not np.array_equal(other.images, load_stack(wool_zip)[0].images)   # the lobe moved with the camera


@pytest.mark.parametrize("bits,grey", [(16, True), (8, False)])
def test_generic_stack_with_lights_json(tmp_path, bits, grey):
    folder, ngt = generic_stack(tmp_path / "stack", N=32, bits=bits, grey=grey)
    stack, _ = load_stack(folder)
    assert stack.kind == "stack" and stack.samples == 14
    np.testing.assert_allclose(np.linalg.norm(stack.lights, axis=1), 1.0, atol=1e-9)   # directions normalised
    res = fit_stack(stack, FitParams(compare=False, kmax=32), gt=ngt)
    ae = angular_error_deg(res.normal, ngt)
    assert ae["mean"] < (0.15 if bits == 16 else 0.4) and ae["p95"] < 0.8, ae


def test_linear_flag_decodes_srgb(wool_zip):
    raw, _ = load_stack(wool_zip)
    lin, _ = load_stack(wool_zip, linear=True)
    x = raw.images
    expect = np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)     # IEC 61966-2-1
    np.testing.assert_allclose(lin.images, expect, rtol=1e-5, atol=1e-7)
    assert lin.images.mean() < raw.images.mean()
