"""Real-data extraction (`dfinenet_train.real_data`): a run stopped half way leaves nothing that
a later run would take as done, reserved sequences are refused, and single KITTI frames get
the layout `dfinenet run --sensor velodyne` reads."""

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


def test_kitti_frames_become_one_folder_with_the_scan_as_a_sensor(tmp_path, monkeypatch):
    """Each frame's three PNGs land under rgb/, depth/ (the ground truth) and sparse_velodyne/,
    named by timestamps a second apart, with the lists and calibration.txt."""
    shown = []

    def show(git, commit, path):
        shown.append(path)
        return path.encode()

    monkeypatch.setattr(real_data, "_git_dir", lambda mirror, repo: tmp_path)
    monkeypatch.setattr(real_data, "_show", show)
    src = {"name": "k", "split": "validation", "layout": "kitti_frames", "repo": "o/r", "commit": "c", "path_in_repo": "examples",
           "frame_ids": ["4", "5"], "depth_factor": 256,
           "intrinsics": {"width": 1216, "height": 352, "fx": 721.5, "fy": 721.5, "cx": 596.6, "cy": 149.9}}
    out = real_data.materialise(src, tmp_path, tmp_path / "out")
    assert (out / "sparse_velodyne" / "1.000000.png").read_bytes() == b"examples/5/sparse_depth.png"
    assert (out / "depth" / "0.000000.png").read_bytes() == b"examples/4/gt_depth.png"
    assert (out / "rgb.txt").read_text().splitlines()[1:] == ["0.000000 rgb/0.000000.png", "1.000000 rgb/1.000000.png"]
    assert "depth_factor 256" in (out / "calibration.txt").read_text()
    assert len(shown) == 6
