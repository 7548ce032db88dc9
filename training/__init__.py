"""MeshTalk training pipeline (Richard et al., ICCV 2021) for meshtalk-edge.

Modules: config (tiny/default settings), mel (log-mel front end matching
inference/include/mt/inference/mel.h), facemodel (ICT FaceKit loader and mesh composer),
data (dataset reader, docs/dataset-format.md), augment (waveform augmentation: noise,
reverberation, band limits, EQ, clipping, level, speed; degraded copies of recording lists),
networks (the MeshTalk building blocks), streaming (the exported single-stream surface both
models share), model (MeshTalk and the regression baseline), train (step 1, step 2, baseline),
export (TorchScript float/int8 + meta.json), eval (metrics), recipe (the whole pipeline in
one command).
"""

FORMAT_VERSION = 1  # meta.json format_version of exported model files
DATASET_FORMAT_VERSION = 1  # dataset.json format_version this reader understands
