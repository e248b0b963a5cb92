"""DFineNet (Zhang et al., 2019) in PyTorch: networks, losses, training, ONNX export, evaluation.

Modules, one concept each:
- ``geometry``: the SfMLearner pose convention, intrinsics scaling, inverse warping;
- ``sensors``: sparse/noisy depth sensor models applied on the fly (design §6);
- ``fill``: the classical pull-push fill the depth graph starts from;
- ``augment``: RGB augmentation so simulated images do not look simulated;
- ``data``: TUM-layout sequences (real TUM or ``dfinenet sim`` output) and training pairs;
- ``nets``: the real-time configuration and the paper configuration (Ma et al. + PoseExpNet);
- ``losses``: supervised, masked multi-scale photometric, smoothness, mask regularisation;
- ``train`` / ``export`` / ``evaluate``: the command-line tools.
"""

CONTRACT_VERSION = "2"
SPARSE_REDUCTION = "block-mean"  # dfinenet.sparse_reduction: how the runtime reduces sparse depth
INPUT_SCALE_INDOOR = 1.0 / 15.0  # paper: sparse depth × 1/15 on TUM
