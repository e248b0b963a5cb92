"""The depth graph's classical start: pull-push fill, pass-through, the block-mean reduction
and the on-the-fly sensors (docs/design.md §4, §6)."""

import numpy as np
import pytest
import torch

from dfinenet_train import sensors
from dfinenet_train.data import resize_depth
from dfinenet_train.fill import GAIN_LIMITS, pull_push, sample_gain, smooth_fill
from dfinenet_train.model import DFineNet


def _sparse(seed=0, keep=0.07, h=240, w=320):
    g = torch.Generator().manual_seed(seed)
    yy, xx = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
    dense = (1.0 + 0.01 * xx + 0.5 * (yy > h // 2)).float()[None, None]
    return dense, dense * (torch.rand(dense.shape, generator=g) < keep)


def test_pull_push_keeps_every_sample_and_fills_every_hole():
    _, sparse = _sparse()
    fill = pull_push(sparse)
    has = sparse > 0
    assert torch.equal(fill[has], sparse[has])
    assert bool((fill > 0).all()) and bool(torch.isfinite(fill).all())


def test_pull_push_hole_takes_the_smallest_block_mean_around_it():
    sparse = torch.zeros(1, 1, 16, 16)
    sparse[0, 0, 0, 0], sparse[0, 0, 1, 1] = 2.0, 4.0  # one 2×2 block with two samples
    sparse[0, 0, 15, 15] = 8.0
    fill = pull_push(sparse)
    assert fill[0, 0, 0, 1] == pytest.approx(3.0) and fill[0, 0, 1, 0] == pytest.approx(3.0)
    assert fill[0, 0, 14, 14] == pytest.approx(8.0)
    assert fill[0, 0, 3, 3] == pytest.approx(3.0)  # the 4×4 block holds only the first pair
    assert fill[0, 0, 8, 0] == pytest.approx((2 + 4 + 8) / 3)  # nothing nearer: the global mean


def test_pull_push_fills_a_wide_hole_from_the_nearest_samples_not_the_whole_image():
    sparse = torch.zeros(1, 1, 240, 320)
    sparse[0, 0, :16, :16], sparse[0, 0, :16, 304:] = 2.0, 10.0  # two patches, 288 pixels apart
    fill = pull_push(sparse)
    assert fill[0, 0, 0, 40] == pytest.approx(2.0)  # two coarse blocks from the near patch
    assert fill[0, 0, 100, 300] == pytest.approx(10.0)
    assert fill[0, 0, 0, 180] == pytest.approx(10.0)  # nearer the far patch
    assert fill[0, 0, 0, 160] == pytest.approx(6.0)  # beyond the spread's reach: the global mean


def test_pull_push_of_a_constant_is_that_constant_and_of_nothing_is_zero():
    sparse = torch.zeros(2, 1, 32, 48)
    sparse[0, 0, ::7, ::5] = 1.5
    fill = pull_push(sparse)
    assert torch.allclose(fill[0], torch.full_like(fill[0], 1.5))
    assert torch.equal(fill[1], torch.zeros_like(fill[1]))
    with pytest.raises(ValueError):
        pull_push(torch.zeros(1, 1, 30, 40))


def test_a_net_with_zero_correction_outputs_the_fill_exactly():
    torch.manual_seed(3)
    for config in ("realtime", "realtime-smooth", "realtime-gain", "paper"):
        model = DFineNet(config)
        model.train()
        with torch.no_grad():  # BatchNorm statistics away from the identity
            for _ in range(2):
                model.depth_net(torch.randn(1, 3, 240, 320), torch.rand(1, 1, 240, 320))
        model.eval()
        _, sparse = _sparse(seed=4)
        with torch.no_grad():
            depth = model.depth(torch.rand(1, 3, 240, 320), sparse)
        fill = pull_push(sparse)
        assert torch.allclose(depth, fill, rtol=1e-6, atol=1e-6), config


def test_a_trusted_sample_passes_through_whatever_the_correction():
    model = DFineNet("realtime")
    head = model.depth_net.head.pred
    with torch.no_grad():
        head.bias[:4] = 0.7  # δ of the 2×2 sub-pixels (DepthToSpace groups by channel): fill × e^0.7 …
        head.bias[4:] = 40.0  # … and full confidence in the input samples
    model.eval()
    _, sparse = _sparse(seed=5)
    with torch.no_grad():
        depth = model.depth(torch.rand(1, 3, 240, 320), sparse)
    has = sparse > 0
    assert torch.allclose(depth[has], sparse[has], rtol=1e-6)
    assert torch.allclose(depth[~has], pull_push(sparse)[~has] * float(np.exp(0.7)), rtol=1e-5)


def test_smooth_fill_is_the_mean_of_the_samples_in_the_blocks_around_and_the_fill_where_none():
    sparse = torch.zeros(1, 1, 32, 48)  # 8×12 blocks of 4×4
    sparse[0, 0, 10, 10], sparse[0, 0, 10, 12], sparse[0, 0, 30, 46] = 1.0, 3.0, 8.0  # blocks (2,2) (2,3) (7,11)
    fill = pull_push(sparse)
    smooth = smooth_fill(sparse, fill, block=4, blocks=5)
    at = lambda y, x: float(smooth[0, 0, y, x])  # noqa: E731
    assert at(10, 11) == pytest.approx(2.0) and at(4, 4) == pytest.approx(2.0)  # both within 2 blocks
    assert at(0, 0) == pytest.approx(1.0)  # block (0,0): only the one in block column 2
    assert at(10, 20) == pytest.approx(3.0)  # block (2,5): only the one in block column 3
    assert at(31, 47) == pytest.approx(8.0) and at(20, 36) == pytest.approx(8.0)  # at the border, 2 blocks away
    assert at(20, 20) == float(fill[0, 0, 20, 20])  # block (5,5): none within 2 blocks


def test_the_blend_moves_the_base_to_the_smooth_fill():
    model = DFineNet("realtime-smooth")
    with torch.no_grad():
        model.depth_net.head.pred.bias[8:] = 2.0  # β = min(1, 2): the smooth fill; δ = 0, c = ½
    model.eval()
    _, sparse = _sparse(seed=6)
    with torch.no_grad():
        depth = model.depth(torch.rand(1, 3, 240, 320), sparse)
    smooth = smooth_fill(sparse, pull_push(sparse))
    has = sparse > 0
    assert torch.allclose(depth[~has], smooth[~has], rtol=1e-5)
    assert torch.allclose(depth[has], 0.5 * (sparse[has] + smooth[has]), rtol=1e-5)


def test_the_sample_gain_brings_a_wrong_depth_to_accurate_samples():
    dense, sparse = _sparse(seed=7)
    out = sample_gain(0.9 * dense, sparse)  # a net 10 % short everywhere, accurate samples
    covered = torch.nn.functional.max_pool2d((sparse > 0).float(), 5, 1, 2) > 0
    assert float(covered.float().mean()) > 0.8
    assert torch.allclose(out[covered], dense[covered], rtol=1e-5)
    assert torch.equal(out[~covered], 0.9 * dense[~covered])  # no sample in the window: as it was


def test_the_sample_gain_leaves_depth_alone_under_noisy_input_and_without_samples():
    dense, _ = _sparse()
    rng = np.random.default_rng(8)
    noisy = torch.from_numpy(sensors.paper(dense[0, 0].numpy(), rng))[None, None]  # σ = 0.5·D
    depth = 0.9 * dense
    assert torch.equal(sample_gain(depth, noisy), depth)
    nothing = sample_gain(depth, torch.zeros_like(depth))
    assert torch.equal(nothing, depth) and bool(torch.isfinite(nothing).all())


def test_the_sample_gain_is_bounded_and_differentiable():
    dense, sparse = _sparse(seed=9)
    far = torch.where(sparse > 0, 10.0 * dense, sparse)  # samples 10× the depth, all agreeing
    depth = dense.clone().requires_grad_(True)
    out = sample_gain(depth, far)
    low, high = GAIN_LIMITS
    assert bool((out >= (1 + low) * dense - 1e-6).all()) and bool((out <= (1 + high) * dense + 1e-6).all())
    out.sum().backward()
    assert bool(torch.isfinite(depth.grad).all())


def test_block_mean_reduction_is_unbiased_and_keeps_missing_missing():
    rng = np.random.default_rng(0)
    truth = np.full((480, 640), 2.0, np.float32)
    noisy = sensors.paper(truth, rng, keep=0.5, noise=0.3)
    reduced = resize_depth(noisy, 240, 320)
    assert abs(float(reduced[reduced > 0].mean()) - 2.0) < 0.01  # a minimum would be far below
    block = np.zeros((4, 4), np.float32)
    block[0, 0], block[0, 1], block[3, 3] = 1.0, 3.0, np.nan
    assert resize_depth(block, 2, 2).tolist() == [[2.0, 0.0], [0.0, 0.0]]


@pytest.mark.parametrize("name", sensors.NAMES)
def test_every_sensor_gives_finite_positive_samples_of_the_scene(name):
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[0:480, 0:640]
    depth = (1.5 + 0.002 * xx + (xx > 300) * 1.0).astype(np.float32)
    k = np.array([[517.3, 0, 318.6], [0, 516.5, 255.3], [0, 0, 1.0]])
    rgb = (np.random.default_rng(2).random((3, 240, 320)) * 255).astype(np.uint8)
    out = sensors.apply(name, depth, k, rng, rgb)
    has = out > 0
    assert out.shape == depth.shape and np.isfinite(out).all() and has.any()
    if name != "mix":  # the mix may add gross outliers on purpose
        assert np.median(np.abs(out[has] - depth[has]) / depth[has]) < 0.5
    if name == "vio":
        assert 150 <= has.sum() <= 1000
    if name in ("tof", "stereo"):
        assert has.mean() > 0.5 and not has[:, 299:302].all()  # dense, with a hole at the edge


def test_wide_holes_remove_whole_regions_and_keep_the_rest_as_it_was():
    rng = np.random.default_rng(3)
    dense = np.full((480, 640), 2.0, np.float32)
    cut = sensors.wide_holes(dense, rng, count=1)
    gone = cut == 0
    assert 0.0 < gone.mean() < 0.5 and np.array_equal(cut[~gone], dense[~gone])
    ys, xs = np.nonzero(gone)
    assert np.ptp(ys) >= 0.04 * 640 and np.ptp(xs) >= 0.04 * 640  # one region, not scattered pixels
