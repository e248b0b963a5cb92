"""A 20-step training run on a tiny simulated sequence lowers the loss, and resumes."""

import csv
import json

from dfinenet_train import train


def _run(seq, out, steps, resume=False, extra=()):
    # the fixture sequence is 320×240; the pull-push fill needs sides divisible by 16
    args = ["--data", str(seq), "--out", str(out), "--steps", str(steps), "--batch", "2", "--sensor", "paper",
            "--depth-size", "240x320", "--pose-size", "120x160", "--lr", "1e-3", "--checkpoint-every", "10", "--quiet"]
    return train.train(train.parser().parse_args(args + list(extra) + (["--resume"] if resume else [])))


def test_twenty_steps_lower_the_loss(sim_sequence, tmp_path):
    summary = _run(sim_sequence, tmp_path, 20)
    first, last = summary["first_losses"], summary["last_losses"]
    assert sum(last) / len(last) < 0.8 * sum(first) / len(first), summary
    rows = list(csv.DictReader((tmp_path / "losses.csv").open()))
    assert len(rows) == 20 and {"supervised", "relative", "vs_fill", "photometric", "smoothness", "mask"} <= set(rows[0])
    assert json.loads((tmp_path / "summary.json").read_text())["steps"] == 20


def test_resume_continues_from_the_checkpoint(sim_sequence, tmp_path):
    _run(sim_sequence, tmp_path, 10, extra=["--keep-every", "5"])
    summary = _run(sim_sequence, tmp_path, 15, resume=True, extra=["--keep-every", "5"])
    rows = list(csv.DictReader((tmp_path / "losses.csv").open()))
    assert [int(r["step"]) for r in rows] == list(range(1, 16))
    assert len(summary["last_losses"]) == 5
    assert sorted(p.name for p in tmp_path.glob("step_*.pt")) == ["step_10.pt", "step_15.pt", "step_5.pt"]


def test_paper_configuration_takes_a_training_step():
    """The paper's networks (Ma et al. ResNet-34 depth net, PoseExpNet) wired to the same losses."""
    import torch

    from dfinenet_train.model import DFineNet
    from dfinenet_train.train import make_optimizer

    torch.manual_seed(0)
    model = DFineNet("paper", depth_size=(96, 128), pose_size=(96, 128))
    assert sum(p.numel() for p in model.depth_net.parameters()) > 20e6  # ResNet-34 scale, not a toy
    b, h, w = 2, 96, 128
    k = torch.tensor([[100.0, 0, 63.5], [0, 100.0, 47.5], [0, 0, 1]]).expand(b, 3, 3)
    gt = torch.rand(b, 1, h, w) * 3 + 1
    batch = {"rgb_prev": torch.rand(b, 3, h, w), "rgb_cur": torch.rand(b, 3, h, w), "gt_prev": gt, "gt_cur": gt,
             "sparse_prev": gt * (torch.rand(b, 1, h, w) < 0.07), "sparse_cur": gt * (torch.rand(b, 1, h, w) < 0.07), "k": k}
    opt = make_optimizer(model)
    loss, terms, depth, pose = model(batch)
    loss.backward()
    opt.step()
    assert depth.shape == (b, 1, h, w) and pose.shape == (b, 6)
    assert all(torch.isfinite(torch.tensor(v)) for v in terms.values())
    assert all(p.grad is not None for p in model.pose_net.parameters())  # masks and pose both trained


def test_averaged_checkpoints_hold_the_mean_of_their_weights(sim_sequence, tmp_path):
    import torch

    _run(sim_sequence, tmp_path, 10, extra=["--keep-every", "5"])
    first = torch.load(tmp_path / "step_5.pt", weights_only=False)["model"]
    last = torch.load(tmp_path / "step_10.pt", weights_only=False)["model"]
    model, ckpt = train.load_averaged_model([tmp_path / "step_5.pt", tmp_path / "step_10.pt"])
    assert ckpt["step"] == 10
    averaged = model.state_dict()
    moved = [k for k, v in first.items() if v.is_floating_point() and not torch.equal(v, last[k])]
    assert moved, "ten steps changed no weight"
    for k in moved:
        assert torch.allclose(averaged[k], (first[k] + last[k]) / 2, atol=1e-7), k
