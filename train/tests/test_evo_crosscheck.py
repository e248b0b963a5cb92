"""`dfinenet eval`'s ATE (rigid and with scale) and RPE equal the `evo` package's APE/RPE on
the same files (1e-6 m). The RPE over 1 s is the same code with a longer step (a Rust test).

The trajectory is a real run of the shipped model (`dfinenet run`) on a simulated sequence,
scored against the sequence's groundtruth.txt by both tools.
"""

import json
import subprocess

import numpy as np
from evo.core import metrics, sync
from evo.tools import file_interface

from conftest import dfinenet_binary


def test_ate_and_rpe_match_evo(sim_sequence, tmp_path):
    run = tmp_path / "run"
    binary = str(dfinenet_binary())
    subprocess.run([binary, "run", "--input", str(sim_sequence), "--out", str(run), "--sensor", "paper", "--quiet"], check=True, capture_output=True)
    report = tmp_path / "eval.json"
    subprocess.run([binary, "eval", "--gt", str(sim_sequence), "--pred", str(run), "--json", str(report)], check=True, capture_output=True)
    ours = json.loads(report.read_text())["ours"]["pose"]

    ref = file_interface.read_tum_trajectory_file(str(sim_sequence / "groundtruth.txt"))
    est = file_interface.read_tum_trajectory_file(str(run / "trajectory.txt"))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    assert ours["poses"] == ref.num_poses

    rpe_t = metrics.RPE(metrics.PoseRelation.translation_part, delta=1, delta_unit=metrics.Unit.frames, all_pairs=False)
    rpe_t.process_data((ref, est))
    rpe_r = metrics.RPE(metrics.PoseRelation.rotation_angle_deg, delta=1, delta_unit=metrics.Unit.frames, all_pairs=False)
    rpe_r.process_data((ref, est))
    aligned = est.__class__(poses_se3=est.poses_se3, timestamps=est.timestamps)
    aligned.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, aligned))

    scaled = est.__class__(poses_se3=est.poses_se3, timestamps=est.timestamps)
    scaled.align(ref, correct_scale=True)
    ape_scaled = metrics.APE(metrics.PoseRelation.translation_part)
    ape_scaled.process_data((ref, scaled))

    rmse = metrics.StatisticsType.rmse
    np.testing.assert_allclose(ours["ate_rmse_m"], ape.get_statistic(rmse), atol=1e-6)
    np.testing.assert_allclose(ours["ate_scaled_rmse_m"], ape_scaled.get_statistic(rmse), atol=1e-6)
    np.testing.assert_allclose(ours["rpe_trans_rmse_m"], rpe_t.get_statistic(rmse), atol=1e-6)
    np.testing.assert_allclose(ours["rpe_rot_rmse_deg"], rpe_r.get_statistic(rmse), atol=1e-6)
    assert ape.get_statistic(rmse) > 0  # a real trajectory, not two identical files
