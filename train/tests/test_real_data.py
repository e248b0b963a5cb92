"""Real-data extraction (`dfinenet_train.real_data`): a run stopped half way leaves nothing that
a later run would take as done, and reserved sequences are refused."""

import pytest

from dfinenet_train import real_data


def _source(layout: str) -> dict:
    return {"name": "seq", "split": "validation", "layout": layout}


def test_a_failed_extraction_leaves_no_folder_and_the_next_one_completes(tmp_path, monkeypatch):
    def half_then_fail(src, mirror, out):
        (out / "rgb.txt").write_text("0.0 rgb/0.png\n")  # what the TUM layout writes first
        raise SystemExit("ground truth: no mirror")

    def whole(src, mirror, out):
        (out / "rgb.txt").write_text("0.0 rgb/0.png\n")
        (out / "groundtruth.txt").write_text("0.0 0 0 0 0 0 0 1\n")

    monkeypatch.setitem(real_data.LAYOUTS, "half", half_then_fail)
    monkeypatch.setitem(real_data.LAYOUTS, "whole", whole)
    with pytest.raises(SystemExit):
        real_data.materialise(_source("half"), tmp_path, tmp_path)
    assert not (tmp_path / "seq").exists()
    out = real_data.materialise(_source("whole"), tmp_path, tmp_path)
    assert (out / "groundtruth.txt").exists() and not (tmp_path / "seq.partial").exists()


def test_reserved_sequences_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="reserved"):
        real_data.materialise({"name": "x", "split": "reserved-do-not-use"}, tmp_path, tmp_path)
