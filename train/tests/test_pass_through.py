"""The sample pass-through at sensor resolution (docs/design.md §4): training's copy of the
runtime's rule gives the runtime's numbers, and its gates."""

import numpy as np
import pytest

from dfinenet_train import pass_through


def _shared_case():
    """The case `runtime/src/sample_pass_through.rs` tests with the same numbers."""
    h, w = 30, 40
    y, x = np.mgrid[0:h, 0:w]
    depth = (1 + 0.02 * x + 0.5 * (y > 15)).astype(np.float32)
    has = (x * 7 + y * 3) % 11 == 0
    samples = np.where(has, depth.astype(np.float64) * (1 + 0.0271 * (((x + y) % 3) - 1)), 0).astype(np.float32)
    return depth, samples


def test_the_runtime_and_training_agree_on_the_shared_case():
    depth, samples = _shared_case()
    out, gain, averaged, holes = pass_through.apply(depth, samples)
    assert gain == pytest.approx(0.7583333, abs=1e-6) and averaged == 0.0
    assert holes == pytest.approx(0.09479166, abs=1e-6)  # one sample in 11: just past the gate
    assert pass_through.gains(depth, samples)[3] == pytest.approx(0.02725, abs=1e-7)
    assert float(out.astype(np.float64).sum()) == pytest.approx(1948.1657, abs=1e-3)
    for (yy, xx), want in (((16, 3), 1.556816), ((15, 20), 1.4141325), ((0, 0), 0.97944915), ((29, 39), 2.276124)):
        assert out[yy, xx] == pytest.approx(want, abs=1e-5)


def test_accurate_samples_pass_through_and_noisy_or_dense_ones_do_not():
    depth = np.full((30, 40), 2.0, np.float32)
    has = np.zeros_like(depth, bool)
    has[::2, ::3] = True
    out, gain, _, _ = pass_through.apply(depth, np.where(has, 2.02, 0).astype(np.float32))
    assert gain == 1.0 and np.all(out[has] == np.float32(2.02))
    assert np.all((out[~has] >= 2.0) & (out[~has] < 2.02))
    noisy = np.where(has, np.where(np.arange(40) % 2 == 0, 2.6, 1.4), 0).astype(np.float32)
    out, gain, averaged, holes = pass_through.apply(depth, noisy)
    assert gain == averaged == holes == 0.0 and np.array_equal(out, depth)
    # dense and 2.5 % off: not written through, and past the averaged gate too
    out, gain, averaged, _ = pass_through.apply(depth, np.full_like(depth, 2.05))
    assert gain == averaged == 0.0 and np.array_equal(out, depth)


def test_dense_accurate_samples_add_their_averaged_residual_as_the_runtime_does():
    """The first case of the runtime's `dense_accurate_samples_add_…` test."""
    h, w = 30, 40
    depth = np.full((h, w), 2.0, np.float32)
    samples = np.where(np.arange(h * w).reshape(h, w) % 3 == 0, 0, 2.01).astype(np.float32)
    out, gain, averaged, _ = pass_through.apply(depth, samples)
    assert (gain, averaged) == (0.0, 1.0)
    assert np.all((out > 2.009) & (out < 2.01))


def test_no_valid_sample_changes_nothing():
    depth = np.full((8, 16), 3.0, np.float32)
    bad = np.tile(np.array([np.nan, -1.0, np.inf, 0.0], np.float32), (8, 4))
    out, gain, averaged, holes = pass_through.apply(depth, bad)
    assert gain == averaged == holes == 0.0 and np.array_equal(out, depth)


def test_holes_in_dense_input_take_their_nearest_samples_value_as_the_runtime_does():
    """The runtime's `holes_in_dense_input_take_…` test: rows 10..44 have no sample, 2 m above
    them and 3 m below, and the net says 5 m inside the band."""
    h, w = 80, 24
    y = np.arange(h)[:, None].repeat(w, 1)
    samples = np.where((y >= 10) & (y < 44), 0, np.where(y < 10, 2.0, 3.0)).astype(np.float32)
    depth = np.where(samples > 0, samples, 5.0).astype(np.float32)
    out, gain, averaged, holes = pass_through.apply(depth, samples)
    assert (gain, averaged, holes) == (0.0, 1.0, 1.0)
    for row in range(10, 44):
        up, down = row + 1 - 10, 44 - row
        distance, near = (up, 2.0) if up <= down else (down, 3.0)
        weight = np.clip((distance - 2) / 4, 0, 1) * np.clip((16 - distance) / 8, 0, 1)
        assert np.allclose(out[row], 5.0 + weight * (near - 5.0), atol=1e-6), row
    assert out[26, 0] == 5.0 and out[16, 0] == 2.0


def test_near_full_input_fills_its_one_pixel_holes_as_the_runtime_does():
    """The runtime's `near_full_input_fills_…` test: every tenth column missing (90 % density),
    2 m left of it and 3 m right, the net says 2.5 m there; at 60 % the gaps keep the net's."""
    h, w = 30, 40
    x = np.arange(w)[None, :].repeat(h, 0) % 10
    samples = np.where(x == 5, 0, np.where(x < 5, 2.0, 3.0)).astype(np.float32)
    depth = np.where(samples > 0, samples, 2.5).astype(np.float32)
    out, _, _, holes = pass_through.apply(depth, samples)
    assert holes == 1.0 and np.array_equal(out, np.where(x == 5, 2.0, samples))
    sparser = np.where((x >= 5) & (x < 9), 0, samples).astype(np.float32)
    out, _, _, holes = pass_through.apply(depth, sparser)
    assert holes == 1.0 and np.array_equal(out, depth)


def test_the_nearest_sample_map_is_the_exact_distance_within_reach():
    from scipy import ndimage

    rng = np.random.default_rng(3)
    for density in (0.3, 0.02, 0.002):
        sparse = np.where(rng.random((60, 70)) < density, rng.uniform(0.5, 5, (60, 70)), 0).astype(np.float32)
        d2, nearest = pass_through.nearest_sample(sparse)
        distance, (iy, ix) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
        within = distance <= pass_through.REACH
        assert np.array_equal(d2[within], (distance[within] ** 2).astype(np.float32))
        # the sample found lies at that distance (on a tie either may be the one taken)
        assert np.all(np.isin(nearest[within], sparse[sparse > 0]))
        assert np.all(np.isinf(d2[distance > pass_through.REACH * np.sqrt(2)]))


def test_a_sample_far_nearer_than_its_surroundings_leaves_no_depth_below_the_floor():
    """The runtime's test of the same name, same numbers."""
    h, w = 30, 30
    depth = np.full((h, w), 2.0, np.float32)
    y, x = np.mgrid[0:h, 0:w]
    samples = np.where((x % 3 == 0) & (y % 2 == 0), 2.02, 0.0).astype(np.float32)
    depth[14, 15], samples[14, 15] = 50.0, 2.0
    out, gain, _, _ = pass_through.apply(depth, samples)
    assert gain == 1.0
    assert out[14, 16] == np.float32(pass_through.MIN_DEPTH_M) and out.min() >= np.float32(pass_through.MIN_DEPTH_M)


def _shared_colour_case():
    """The case `runtime/src/colour_edges.rs` tests with the same numbers: walls at 2 and 3 m
    meeting at column 20, exact samples on every third column of every other row, a faint
    colour edge at the same column (±3 levels, with texture), and a ramp across the step."""
    h, w = 30, 40
    i = np.arange(w * h)
    x, y = i % w, i // w
    samples = np.where((x % 3 == 0) & (y % 2 == 0), np.where(x < 20, 2.0, 3.0), 0).astype(np.float32).reshape(h, w)
    texture, base = (i * 7) % 5, np.where(x < 20, 97, 103)
    rgb = np.stack([base + texture, base, base - texture], -1).astype(np.uint8).reshape(h, w, 3)
    depth = (2.0 + np.clip(x - 16.0, 0, 8) / 8.0 + 0.01 * ((i * 5) % 7)).astype(np.float32).reshape(h, w)
    return depth, samples, rgb


def test_the_runtime_and_training_agree_on_the_colour_edges_case():
    depth, samples, rgb = _shared_colour_case()
    out, colour_gain = pass_through.colour_edges(depth, samples, rgb, 0.8)
    assert colour_gain == pytest.approx(0.91079187, abs=1e-6)
    assert float(out.astype(np.float64).sum()) == pytest.approx(3024.5402, abs=1e-3)
    for (yy, xx), want in (((3, 19), 2.2732732), ((8, 21), 2.665), ((0, 17), 2.0420308), ((29, 22), 2.9328566)):
        assert out[yy, xx] == pytest.approx(want, abs=1e-5)


def test_colour_edges_need_colour_that_predicts_the_samples():
    depth, samples, rgb = _shared_colour_case()
    flat = np.full_like(rgb, 90)
    assert pass_through.colour_edges(depth, samples, flat, 1.0) == (depth, 0.0)
    # the colour edge 4 pixels off the samples' edge: depth not registered to the image
    shifted = np.roll(rgb, 4, axis=1)
    assert pass_through.colour_edges(depth, samples, shifted, 1.0)[1] == 0.0
    assert pass_through.colour_edges(depth, samples, rgb, 0.0)[1] == 0.0
    # noisy samples: the pass-through's gain is 0, so apply() leaves colour alone as well
    noisy = np.where(samples > 0, samples * np.where(np.arange(samples.size).reshape(samples.shape) % 2, 1.3, 0.7), 0)
    out, gain, _, _ = pass_through.apply(depth, noisy.astype(np.float32), rgb)
    assert gain == 0.0 and np.array_equal(out, depth)
