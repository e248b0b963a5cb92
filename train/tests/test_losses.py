"""The losses behave as the paper's definitions require, on real simulated frames."""

import numpy as np
import pytest
import torch

from dfinenet_train import losses
from dfinenet_train.data import TumSequence, load_sequence
from dfinenet_train.geometry import inverse_warp, pose_vec_to_matrix


def _pair(seq_path, i=5):
    seq = TumSequence.open(seq_path)
    s = load_sequence(seq, 240, 320)
    prev, cur = seq.world_from_cam[i - 1], seq.world_from_cam[i]
    prev_from_cur = torch.from_numpy(np.linalg.inv(prev) @ cur).float()[None]
    rgb = s.rgb[[i - 1, i]].float() / 255.0
    gt = s.gt[[i - 1, i]]
    zeros = torch.zeros_like(gt[:1])
    pair = losses.PairInputs(rgb[:1], rgb[1:], zeros, zeros, torch.from_numpy(s.k).float()[None])
    return pair, gt[:1], gt[1:], prev_from_cur


def test_photometric_loss_is_near_zero_with_true_depth_and_pose_and_grows_with_pose_error(clean_sim_sequence):
    pair, d_prev, d_cur, t_true = _pair(clean_sim_sequence)
    # full resolution: the synthesised view equals the real one except at occlusions
    synth, valid = inverse_warp(pair.rgb_prev, d_cur, t_true, pair.k)
    residual = (synth - pair.rgb_cur).abs().mean(1, keepdim=True)[valid > 0]
    assert float(residual.median()) < 1e-4, float(residual.median())
    true = float(losses.photometric_loss(pair, d_prev, d_cur, t_true))
    errors = []
    for eps in (0.003, 0.01, 0.03, 0.1):
        t = t_true.clone()
        t[:, :3, :3] = pose_vec_to_matrix(torch.tensor([[0.0, 0.0, 0.0, eps, -eps, eps]]))[:, :3, :3] @ t[:, :3, :3]
        t[:, :3, 3] += eps
        errors.append(float(losses.photometric_loss(pair, d_prev, d_cur, t)))
    # what is left with the truth: occlusion edges, and coarse scales where pooled depth
    # mixes foreground and background (measured 0.023; identity pose gives ~0.12)
    assert true < 0.03, true
    assert true < errors[0] < errors[1] < errors[2] < errors[3], (true, errors)
    assert errors[1] > 3 * true, (true, errors)


def test_photometric_loss_counts_only_pixels_without_input_depth(sim_sequence):
    pair, d_prev, d_cur, t = _pair(sim_sequence)
    wrong = d_cur * 1.5  # a wrong depth everywhere
    base = float(losses.photometric_loss(pair, d_prev, wrong, t))
    full = losses.PairInputs(pair.rgb_prev, pair.rgb_cur, torch.ones_like(d_prev), torch.ones_like(d_cur), pair.k)
    # every pixel has input depth → nothing left to compare
    assert base > 0
    assert float(losses.photometric_loss(full, d_prev, wrong, t)) == 0.0


def test_smoothness_is_zero_on_any_plane_and_positive_on_a_bump():
    h, w = 48, 64
    v, u = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    # a tilted plane n·X = d seen by a pinhole camera has inverse depth affine in (u, v)
    inv = 0.3 + 0.002 * u - 0.001 * v
    plane = (1.0 / inv)[None, None]
    assert float(losses.second_order_smoothness(plane)) < 1e-12
    bump = plane.clone()
    bump[..., 20:28, 30:40] *= 0.8
    assert float(losses.second_order_smoothness(bump)) > 1e-3


def test_supervised_loss_ignores_missing_ground_truth():
    gt = torch.tensor([[[[2.0, 0.0], [float("nan"), 4.0]]]])
    pred = torch.tensor([[[[3.0, 100.0], [-50.0, 4.0]]]])
    assert float(losses.supervised_loss(pred, gt)) == pytest.approx(0.5)  # (1² + 0²)/2
    assert float(losses.supervised_loss(pred, torch.zeros_like(gt))) == 0.0


def test_mask_regularisation_prefers_ones():
    ones, halves = [torch.ones(1, 2, 4, 4)], [torch.full((1, 2, 4, 4), 0.5)]
    assert float(losses.mask_regularisation(ones)) < 1e-5 < float(losses.mask_regularisation(halves))


def test_fill_ratio_is_one_for_the_fill_zero_for_the_truth_and_counts_every_image_alike(clean_sim_sequence):
    from dfinenet_train.fill import pull_push
    from dfinenet_train.sensors import paper

    _, _, gt, _ = _pair(clean_sim_sequence)
    rng = np.random.default_rng(3)
    clean = torch.from_numpy(paper(gt[0, 0].numpy(), rng, noise=0.0))[None, None].float()
    noisy = torch.from_numpy(paper(gt[0, 0].numpy(), rng, noise=0.5))[None, None].float()
    sparse, gts = torch.cat([clean, noisy]), torch.cat([gt, gt])
    fill = pull_push(sparse)
    # 1 for the fill itself, unless its RMSE is under the floor (the clean image here can be)
    fill_rmse = ((fill - gts) ** 2).mean((1, 2, 3)).sqrt()
    expected = (fill_rmse / fill_rmse.clamp(min=losses.FILL_RMSE_FLOOR_M)).mean()
    assert fill_rmse[1] > 0.1 and abs(float(losses.fill_ratio_loss(fill, gts, sparse)) - float(expected)) < 1e-4
    assert float(losses.fill_ratio_loss(gts, gts, sparse)) < 1e-3
    # the same absolute error costs far more on the accurate image than on the noisy one
    worse = fill + 0.05
    per_image = [float(losses.fill_ratio_loss(worse[i : i + 1], gts[i : i + 1], sparse[i : i + 1])) for i in range(2)]
    assert per_image[0] > 1.5 and per_image[1] < 1.1, per_image
    # an image without any valid ground truth is left out, not a NaN
    empty = torch.cat([gt, torch.zeros_like(gt)])
    assert torch.isfinite(losses.fill_ratio_loss(fill, empty, sparse))


def test_gradient_loss_is_zero_for_the_truth_at_any_scale_and_grows_with_a_blurred_edge(clean_sim_sequence):
    _, _, gt, _ = _pair(clean_sim_sequence)
    assert float(losses.gradient_loss(gt.clamp(min=0.05), gt)) < 1e-6
    assert float(losses.gradient_loss(gt.clamp(min=0.05) * 1.7, gt)) < 1e-5, "scale-invariant"
    blurred = [torch.nn.functional.avg_pool2d(gt.clamp(min=0.05), k, 1, k // 2, count_include_pad=False) for k in (3, 7, 15)]
    costs = [float(losses.gradient_loss(b, gt)) for b in blurred]
    assert 0.0 < costs[0] < costs[1] < costs[2], costs
    # missing ground truth does not count, whatever is predicted there
    holes = gt.clone()
    holes[..., 100:140, 100:180] = 0.0
    noisy = gt.clamp(min=0.05).clone()
    noisy[..., 100:140, 100:180] = torch.rand_like(noisy[..., 100:140, 100:180]) * 10 + 0.1
    assert float(losses.gradient_loss(noisy, holes)) < 1e-6
    assert float(losses.gradient_loss(noisy, torch.zeros_like(gt))) == 0.0


def test_loss_weights_come_from_the_command_line():
    from dfinenet_train.train import loss_weight, parser

    args = parser().parse_args(["--data", "x", "--out", "y", "--loss-weight", "gradient=0.5", "--loss-weight", "smoothness=0"])
    assert dict(args.loss_weight) == {"gradient": 0.5, "smoothness": 0.0}
    for bad in ("gradient", "nope=1", "gradient=x", "gradient=-1", "gradient=nan", "gradient=inf"):
        with pytest.raises(Exception):
            loss_weight(bad)
