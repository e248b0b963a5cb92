"""A 20-step training run on a tiny simulated sequence lowers the loss, and resumes."""

import csv
import json

from dfinenet_train import train


def _run(seq, out, steps, resume=False):
    args = ["--data", str(seq), "--out", str(out), "--steps", str(steps), "--batch", "2", "--sensor", "paper",
            "--depth-size", "120x160", "--pose-size", "60x80", "--lr", "1e-3", "--checkpoint-every", "10", "--quiet"]
    return train.train(train.parser().parse_args(args + (["--resume"] if resume else [])))


def test_twenty_steps_lower_the_loss(sim_sequence, tmp_path):
    summary = _run(sim_sequence, tmp_path, 20)
    first, last = summary["first_losses"], summary["last_losses"]
    assert sum(last) / len(last) < 0.8 * sum(first) / len(first), summary
    rows = list(csv.DictReader((tmp_path / "losses.csv").open()))
    assert len(rows) == 20 and {"supervised", "photometric", "smoothness", "mask"} <= set(rows[0])
    assert json.loads((tmp_path / "summary.json").read_text())["steps"] == 20


def test_resume_continues_from_the_checkpoint(sim_sequence, tmp_path):
    _run(sim_sequence, tmp_path, 10)
    summary = _run(sim_sequence, tmp_path, 15, resume=True)
    rows = list(csv.DictReader((tmp_path / "losses.csv").open()))
    assert [int(r["step"]) for r in rows] == list(range(1, 16))
    assert len(summary["last_losses"]) == 5
