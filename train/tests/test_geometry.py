"""The 6-vector → matrix conversion is the runtime's: checked on the runtime's test vectors."""

import json

import numpy as np
import torch

from conftest import REPO
from dfinenet_train.geometry import invert_rigid, pose_vec_to_matrix, scale_intrinsics


def vectors():
    return json.loads((REPO / "tests" / "fixtures" / "pose_vectors.json").read_text())


def test_vec6_to_matrix_matches_the_runtime_test_vectors():
    v = vectors()
    assert v["cases"], "no test vectors"
    for case in v["cases"]:
        m = pose_vec_to_matrix(torch.tensor([case["vec6"]], dtype=torch.float64))[0].numpy()
        np.testing.assert_allclose(m.ravel(), case["matrix_row_major"], atol=1e-12)
        inv = invert_rigid(torch.from_numpy(m)[None])[0].numpy()
        np.testing.assert_allclose(inv.ravel(), case["inverse_row_major"], atol=1e-12)


def test_intrinsics_scaling_keeps_pixel_centres():
    k = torch.tensor([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    half = scale_intrinsics(k, 0.5, 0.5)
    # the image centre stays the centre: (639/2)·0.5 … → 159.5
    assert torch.allclose(half, torch.tensor([[250.0, 0, 159.5], [0, 250.0, 119.5], [0, 0, 1]]))
