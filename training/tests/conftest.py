"""Shared fixtures: a tiny dataset in the on-disk format (written by fixture_data.py) and
one tiny training run (step 1, step 2, baseline; few iterations) reused by the export and
evaluation tests. Threads are limited: the machine is shared."""
import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from training.config import apply_overrides, tiny  # noqa: E402
from training.facemodel import FaceModel, default_facekit_path  # noqa: E402

torch.set_num_threads(2)

# Few iterations: enough for every code path, not for quality (tests of learning use a fixed
# batch).
FAST = ["train.step1_iters=12", "train.step2_iters=12", "train.baseline_iters=6",
        "train.val_every=6", "train.ckpt_every=6", "train.val_batches=1", "train.threads=2"]


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: long-running test")


@pytest.fixture(scope="session")
def face():
    if not (default_facekit_path() / "manifest.json").is_file():
        pytest.skip(f"face model not found at {default_facekit_path()} (set MT_FACEKIT)")
    return FaceModel(None, 6706)


@pytest.fixture(scope="session")
def dataset_dir(tmp_path_factory, face):
    from training.tests.fixture_data import write_dataset
    return write_dataset(tmp_path_factory.mktemp("ds") / "dataset", seed=3,
                         counts=(4, 1, 1), sentences=2, face=face)


@pytest.fixture(scope="session")
def fast_cfg():
    return apply_overrides(tiny(), FAST)


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory, dataset_dir, fast_cfg):
    from training.train import train_segments, train_step2
    out = tmp_path_factory.mktemp("run")
    train_segments("step1", fast_cfg, str(dataset_dir), out, progress=False)
    train_step2(fast_cfg, str(dataset_dir), out, progress=False)
    train_segments("baseline", fast_cfg, str(dataset_dir), out, progress=False)
    return out


@pytest.fixture(scope="session")
def exported(trained_run):
    from training.export import export
    f = trained_run / "model.pt"
    q = trained_run / "model_int8.pt"
    b = trained_run / "baseline.pt"
    export(trained_run / "step2.ckpt", f)
    export(trained_run / "step2.ckpt", q, int8=True)
    export(trained_run / "baseline.ckpt", b)
    return {"float": f, "int8": q, "baseline": b}
