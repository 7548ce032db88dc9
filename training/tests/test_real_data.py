"""The real synthetic dataset generator (build*/bin/meshtalk-lab dataset, docs/dataset-format.md)
feeds the pipeline: the reader accepts it, step 1 runs on it and reports code usage. Skipped
when the generator is not built."""
import json
import subprocess
from pathlib import Path

import pytest
import torch

from training.config import apply_overrides, tiny
from training.data import Dataset, SegmentSampler, vertex_stats
from training.model import MeshTalk
from training.losses import Step1Loss

REPO = Path(__file__).resolve().parents[2]
GENERATOR = REPO / "build" / "bin" / "meshtalk-lab"


@pytest.fixture(scope="module")
def real_dataset(tmp_path_factory):
    if not GENERATOR.is_file():
        pytest.skip(f"{GENERATOR} not built")
    out = tmp_path_factory.mktemp("real") / "dataset"
    subprocess.run([str(GENERATOR), "dataset", "--out", str(out), "--train-identities", "2",
                    "--val-identities", "1", "--test-identities", "1",
                    "--sentences-per-identity", "2", "--seed", "5", "--jobs", "1"],
                   check=True, capture_output=True, timeout=120)
    return out


def test_real_dataset_loads_and_step1_reports_usage(real_dataset, face):
    cfg = apply_overrides(tiny(), ["train.threads=2"])
    ds = Dataset(real_dataset, "train", cfg, face)
    assert len(ds) == 4 and all(s.frames > cfg.train.segment for s in ds.sequences)
    model = MeshTalk(cfg)
    mean, std = vertex_stats(ds, 500, 0)
    model.vertex_mean.copy_(mean)
    model.vertex_std.copy_(std)
    emean, estd = vertex_stats(ds, 500, 0, displacement=True)
    model.expr_mean.copy_(emean)
    model.expr_std.copy_(estd)
    # Identity dominates whole-mesh spread; the expression input uses displacement stats.
    assert float(estd.mean()) < float(std.mean())
    sut = Step1Loss(model, ds.masks, cfg)
    b = SegmentSampler(ds, cfg, 0).batch(2)
    loss, parts = sut(b["mel"], b["mel_end"], b["meshes"], b["template"])
    assert torch.isfinite(loss) and parts.shape == (5,)
    u = sut.usage_stats()
    assert len(u["codes_used"]) == cfg.model.heads and min(u["codes_used"]) >= 1


@pytest.mark.parametrize("bank,engines", [(False, "espeak-ng,flite,festival"),
                                          (True, "espeak-ng")])
def test_the_recipes_dataset_command_gives_training_people_their_own_or_bank_voices(
        tmp_path, bank, engines):
    if not GENERATOR.is_file():
        pytest.skip(f"{GENERATOR} not built")
    from training.recipe import dataset_command
    out = tmp_path / "dataset"
    subprocess.run(dataset_command(GENERATOR, out, (6, 0, 0, 1), 5, bank, engines)
                   + ["--jobs", "1"], check=True, capture_output=True, timeout=120)
    ds = json.loads((out / "dataset.json").read_text())
    assert ds["options"]["voices"] == ("bank" if bank else "personal")
    assert ds["options"]["engines"] == engines.split(",")
    voices = [json.loads((out / "train" / s / "meta.json").read_text())["voice"]
              for s in ds["splits"]["train"]]
    assert len(voices) == 6 and all(("~" in v["name"]) != bank for v in voices), voices
    assert {v["engine"] for v in voices} <= set(engines.split(","))


def test_the_recipe_trains_step2_on_more_people_it_generates(real_dataset, tmp_path):
    import os
    import sys
    from training.tests.conftest import FAST
    from training.checkpoint import load_checkpoint
    out = tmp_path / "recipe"
    cmd = [sys.executable, "-m", "training.recipe", "--config", "tiny", "--data",
           str(real_dataset), "--out", str(out), "--no-progress", "--no-baseline",
           "--eval-sequences", "1", "--step2-people", "1", "--step1-more-iters", "2"]
    for s in FAST:
        cmd += ["--set", s.replace("12", "4").replace("=6", "=2")]
    env = dict(os.environ, PYTHONPATH=str(REPO))

    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)

    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    more = json.loads((out / "dataset_step2" / "dataset.json").read_text())
    assert more["identities"] == {"train": 1, "val": 0, "test": 0}
    # As many sentences each as the given dataset's people say, another seed: other people.
    assert more["options"]["sentences_per_identity"] == 2 and more["options"]["seed"] == 6   # real_dataset: 5
    ck = load_checkpoint(out / "step2.ckpt", "step2")
    assert [Path(d["root"]).name for d in ck["data"]["step2_more_train"]] == ["dataset_step2"]
    seconds = json.loads((out / "recipe.json").read_text())["seconds"]
    assert {"dataset_step2", "step1", "step1_more", "step2"} <= set(seconds)
    # Step 1 on the dataset, then 2 iterations more on both, which step 2 built on.
    first = load_checkpoint(out / "step1_first" / "step1.ckpt", "step1")
    assert first["done"] and "joined" not in first["data"]
    s1 = load_checkpoint(out / "step1.ckpt", "step1")
    assert s1["done"] and s1["iter"] == 2
    assert s1["init_from"]["path"] == str(out / "step1_first" / "step1.ckpt")
    assert [Path(d["root"]).name for d in s1["data"]["joined"]] == [real_dataset.name,
                                                                    "dataset_step2"]
    assert ck["step1"] == s1["history"]


def test_the_recipe_will_not_fine_tune_over_an_older_runs_step1(dataset_dir, trained_run,
                                                                tmp_path):
    import os
    import shutil
    import sys
    out = tmp_path / "old"
    out.mkdir()
    shutil.copy(trained_run / "step1.ckpt", out / "step1.ckpt")
    (out / "dataset_step2").symlink_to(dataset_dir)
    r = subprocess.run([sys.executable, "-m", "training.recipe", "--config", "tiny", "--data",
                        str(dataset_dir), "--out", str(out), "--no-progress", "--step2-people",
                        "1", "--step1-more-iters", "2"], cwd=REPO, capture_output=True,
                       text=True, timeout=120, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert r.returncode == 2
    assert f"{out / 'step1.ckpt'} is a step 1 on the dataset alone" in r.stderr
    assert f"move it to {out / 'step1_first' / 'step1.ckpt'}" in r.stderr
    assert not (out / "step1_first").exists() and not (out / "step2.ckpt").exists()
