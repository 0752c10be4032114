"""The emulated cameras' sensor model (panda_emulation.sensor_model): its figures are the ones it
states, it repeats for a seed, and `none` leaves the exact images alone."""
from __future__ import annotations

import numpy as np
import pytest
from panda_emulation.sensor_model import D435, SensorModel, check_model

F = 579.0   # the overhead camera's focal length (px): 640 x 480 at 45 deg vertical


def flat_scene(z: float = 1.0):
    depth = np.full((480, 640), z, np.float32)
    depth[200:260, 300:340] = z - 0.03          # a rod-sized step, 3 cm nearer
    return np.full((480, 640, 3), 128, np.uint8), depth


def test_depth_noise_grows_with_range_squared_and_is_quantised_to_millimetres():
    for z in (0.5, 1.0):
        rgb, depth = flat_scene(z)
        d = SensorModel('d435', seed=1).depth(depth, F)
        patch = d[300:420, 60:200]
        good = patch[patch > 0]
        want = z * z * D435.subpixel_px / (F * D435.baseline_m)
        assert np.std(good) == pytest.approx(want, rel=0.15), (z, np.std(good), want)
        assert abs(np.mean(good) - z) < 0.2e-3                       # noise, not bias
        np.testing.assert_allclose(np.round(good * 1000), good * 1000, atol=1e-3)


def test_invalid_pixels_at_the_border_beside_edges_and_at_random_and_flying_pixels_between():
    rgb, depth = flat_scene()
    d = SensorModel('d435', seed=2).depth(depth, F)
    b = D435.border_px
    assert (d[:b] == 0).all() and (d[-b:] == 0).all() and (d[:, :b] == 0).all() and (d[:, -b:] == 0).all()
    far = d[300:420, 60:200]
    assert 0.005 < (far == 0).mean() < 0.03                       # about dropout, away from edges
    band = d[197:203, 310:330]                                    # the step's upper edge
    assert (band == 0).mean() > 0.2
    flying = band[(band > 0.972) & (band < 0.998)]               # between the near and the far side
    assert len(flying) > 3


def test_colour_noise_and_exposure_and_the_same_seed_gives_the_same_frames():
    rgb, depth = flat_scene()
    a, b = SensorModel('d435', seed=3), SensorModel('d435', seed=3)
    c1, d1 = a.apply(rgb, depth, F)
    c2, d2 = b.apply(rgb, depth, F)
    np.testing.assert_array_equal(c1, c2)
    np.testing.assert_array_equal(d1, d2)
    c3, _ = a.apply(rgb, depth, F)                                # the next frame: new noise
    assert (c3 != c1).mean() > 0.5
    sd = c1.astype(float)[100:200, 100:200].std()
    want = np.sqrt(128 * 255 / D435.full_well + D435.read_noise ** 2)
    assert sd == pytest.approx(want, rel=0.25)
    assert abs(c1.astype(float).mean() - 128) < 128 * 0.1        # exposure drifts by percent, not more


def test_none_is_the_exact_image_and_an_unknown_model_is_refused():
    rgb, depth = flat_scene()
    c, d = SensorModel('none').apply(rgb, depth, F)
    assert c is rgb and d is depth
    with pytest.raises(ValueError, match='unknown sensor model'):
        check_model('kinect9')


def test_the_emulated_world_applies_it_to_its_frames_and_repeats_a_scene():
    from panda_emulation.emulator import EmulatedWorld
    exact = EmulatedWorld('rod_in_box', camera_width=160, camera_height=120, sensor_model='none')
    noisy = EmulatedWorld('rod_in_box', camera_width=160, camera_height=120, sensor_model='d435')
    try:
        exact.reset('rod_in_box', 5)
        noisy.reset('rod_in_box', 5)
        _, e = exact.capture(['overhead_camera'])
        _, n1 = noisy.capture(['overhead_camera'])
        assert (n1['overhead_camera'][1] == 0).mean() > 0.02 and (e['overhead_camera'][1] == 0).mean() == 0
        assert np.abs(n1['overhead_camera'][0].astype(int) - e['overhead_camera'][0]).mean() > 0.5
        noisy.reset('rod_in_box', 5)
        _, n2 = noisy.capture(['overhead_camera'])
        np.testing.assert_array_equal(n1['overhead_camera'][1], n2['overhead_camera'][1])
    finally:
        exact.close_renderers()
        noisy.close_renderers()
