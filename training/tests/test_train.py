"""Training: losses fall, checkpoints resume, corrupt or mismatched inputs give clear errors,
DistributedDataParallel runs with 2 CPU processes (gloo)."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from training.config import apply_overrides, tiny
from training.data import Dataset, DatasetError, SegmentSampler, vertex_stats
from training.model import MeshTalk
from training.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from training.env import Env
from training.losses import Step1Loss, Step2Loss
from training.loop import run_loop
from training.train import augmented_audio_codes, keep_best_context, train_segments, train_step2

REPO = Path(__file__).resolve().parents[2]


def test_step1_loss_falls_on_a_fixed_batch(dataset_dir, face):
    torch.manual_seed(0)
    cfg = tiny()
    ds = Dataset(dataset_dir, "train", cfg, face)
    model = MeshTalk(cfg)
    mean, std = vertex_stats(ds, 500, 0)
    model.vertex_mean.copy_(mean)
    model.vertex_std.copy_(std)
    mel = torch.cat([s.mel for s in ds.sequences])
    model.audio.mel_mean.copy_(mel.mean(0))
    model.audio.mel_std.copy_(mel.std(0))
    sut = Step1Loss(model, ds.masks, cfg)
    batch = SegmentSampler(ds, cfg, 0).batch(2)
    args = (batch["mel"], batch["mel_end"], batch["meshes"], batch["template"])
    opt = torch.optim.Adam(sut.parameters(), 1e-3)
    with torch.no_grad():
        first = float(sut(*args, True)[0])
    for _ in range(20):
        loss, _ = sut(*args)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        last = float(sut(*args, True)[0])
    assert last < 0.8 * first, (first, last)


def test_step2_loss_falls_on_fixed_codes():
    torch.manual_seed(1)
    cfg = tiny()
    sut = Step2Loss(MeshTalk(cfg).context)
    codes = torch.randint(0, cfg.model.classes, (2, 30, cfg.model.heads))
    audio = torch.randn(2, 30, cfg.model.audio_code)
    mask = torch.ones(2, 30)
    opt = torch.optim.Adam(sut.parameters(), 3e-3)
    first = float(sut(codes, audio, mask)[0])
    for _ in range(40):
        loss, _ = sut(codes, audio, mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(sut(codes, audio, mask)[0]) < 0.5 * first


def test_step2_code_noise_corrupts_the_input_codes_in_training_only():
    torch.manual_seed(2)
    cfg = tiny()
    ctx = MeshTalk(cfg).context
    seen = []
    ctx.register_forward_pre_hook(lambda mod, args: seen.append(args[0].clone()))
    sut = Step2Loss(ctx, code_noise=0.5)
    codes = torch.randint(0, cfg.model.classes, (4, 50, cfg.model.heads))
    audio = torch.randn(4, 50, cfg.model.audio_code)
    mask = torch.ones(4, 50)

    sut.train()
    noisy = float(sut(codes, audio, mask)[0])
    sut.eval()
    clean = float(sut(codes, audio, mask)[0])

    changed = float((seen[0] != codes).float().mean())
    expected = 0.5 * (1 - 1 / cfg.model.classes)
    assert abs(changed - expected) < 0.03, (changed, expected)
    assert torch.equal(seen[1], codes)
    # The targets are the true codes: the loss is their CE under the corrupted inputs' logits.
    with torch.no_grad():
        logits = ctx(seen[0], audio)
    want = float(torch.nn.functional.cross_entropy(logits.flatten(0, 2), codes.flatten()))
    assert noisy == pytest.approx(want, rel=1e-5)
    assert clean != pytest.approx(noisy)


def test_step2_audio_variants_are_reproducible_and_differ_from_the_clean_audio(dataset_dir,
                                                                              face):
    cfg = tiny()
    ds = Dataset(dataset_dir, "train", cfg, face)
    model = MeshTalk(cfg)
    first = augmented_audio_codes(model, ds, cfg, 1, progress=False)
    again = augmented_audio_codes(model, ds, cfg, 1, progress=False)
    other = augmented_audio_codes(model, ds, cfg, 2, progress=False)
    clean = [model.audio_codes(s.mel, s.frames).detach() for s in ds.sequences]
    assert len(first) == len(ds)
    assert all(torch.equal(a, b) for a, b in zip(first, again))
    assert all(a.shape == c.shape for a, c in zip(first, clean))
    assert not torch.allclose(first[0], other[0])
    assert not torch.allclose(first[0], clean[0])


def test_step2_keeps_the_context_model_of_the_lowest_validation_loss_and_trains_on_more_data(
        dataset_dir, tmp_path, trained_run, fast_cfg):
    shutil.copy(trained_run / "step1.ckpt", tmp_path / "step1.ckpt")
    cfg = apply_overrides(fast_cfg, ["train.step2_iters=10", "train.val_every=2",
                                     "train.ctx_keep_best=true",
                                     "train.ctx_aug_variants=2", "train.ctx_code_noise=0.1"])
    train_step2(cfg, str(dataset_dir), tmp_path, progress=False, extra_data=[str(dataset_dir)])
    sut = load_checkpoint(tmp_path / "step2.ckpt", "step2")
    assert [d["root"] for d in sut["data"]["step2_more_train"]] == [sut["data"]["root"]]
    vals = {h["iter"]: h["val"] for h in sut["history"]}
    assert sorted(vals) == [2, 4, 6, 8, 10]
    best_iter = min(vals, key=vals.get)
    assert sut["kept"] == {"iter": best_iter, "val": pytest.approx(vals[best_iter])}
    for k, v in sut["best_context"].items():
        assert torch.equal(sut["model"]["context." + k], v), k
    # Asked again, the finished run is left as it is.
    train_step2(cfg, str(dataset_dir), tmp_path, progress=False)
    assert load_checkpoint(tmp_path / "step2.ckpt", "step2")["kept"] == sut["kept"]


def test_a_finished_step2_gets_its_best_context_model_once(tmp_path, trained_run, fast_cfg):
    ck = load_checkpoint(trained_run / "step2.ckpt", "step2")
    best = {k[len("context."):]: v + 1.0 for k, v in ck["model"].items()
            if k.startswith("context.") and v.is_floating_point()}
    ck.update(best_context=best, best_val=0.5, best_iter=6)
    save_checkpoint(tmp_path / "step2.ckpt", ck)
    cfg = apply_overrides(fast_cfg, ["train.ctx_keep_best=true"])

    assert keep_best_context(tmp_path / "step2.ckpt", fast_cfg) is None   # not asked for
    kept = keep_best_context(tmp_path / "step2.ckpt", cfg)
    again = keep_best_context(tmp_path / "step2.ckpt", cfg)

    assert kept == again == {"iter": 6, "val": 0.5}
    sut = load_checkpoint(tmp_path / "step2.ckpt", "step2")
    for k, v in best.items():
        assert torch.equal(sut["model"]["context." + k], v), k
    assert torch.equal(sut["model"]["decoder.bias"], ck["model"]["decoder.bias"])   # the rest stays


def test_a_non_finite_gradient_skips_its_step_and_the_norm_is_clipped(tmp_path):
    """One bad batch (an inf in its input) must not turn every weight into NaN: its step is
    skipped and counted; the logged gnorm is the gradient's norm before clipping."""
    class Toy(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.lin = torch.nn.Linear(3, 1)

        def forward(self, x):
            return (self.lin(x) ** 2).mean(), torch.zeros(0)

    torch.manual_seed(3)
    cfg = apply_overrides(tiny(), ["train.warmup=1", "train.baseline_grad_clip=0.5"])
    toy = Toy()
    batches = iter([torch.full((4, 3), 10.0), torch.full((4, 3), float("inf")),
                    torch.full((4, 3), 10.0)])
    before = [p.detach().clone() for p in toy.parameters()]
    res = run_loop(Env(None, 1), "baseline", cfg, tmp_path, toy, list(toy.parameters()), 3,
                   lambda: (next(batches),), lambda: 0.0, [], lambda: {}, None, False,
                   np.random.default_rng(0))
    rec = res["history"][-1]
    assert rec["skipped"] == 1
    assert np.isfinite(rec["train"])             # the bad batch is not in the running loss
    assert all(torch.isfinite(p).all() for p in toy.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, toy.parameters()))
    # The first batch's gradient norm is far above the clip: logged unclipped.
    assert rec["gnorm"] > 10 * 0.5
    # Resumed, the count goes on from the checkpoint's.
    batches = iter([torch.full((4, 3), float("inf")), torch.full((4, 3), 10.0)])
    ck = load_checkpoint(tmp_path / "baseline.ckpt", "baseline")
    res = run_loop(Env(None, 1), "baseline", cfg, tmp_path, toy, list(toy.parameters()), 5,
                   lambda: (next(batches),), lambda: 0.0, [], lambda: {}, ck, False,
                   np.random.default_rng(0))
    assert res["history"][-1]["iter"] == 5 and res["history"][-1]["skipped"] == 2


def test_checkpoint_resumes(dataset_dir, tmp_path):
    base = ["train.threads=2", "train.val_batches=1", "train.val_every=3", "train.ckpt_every=3"]
    cfg = apply_overrides(tiny(), base + ["train.step1_iters=3"])
    train_segments("baseline", apply_overrides(cfg, ["train.baseline_iters=3"]),
                   str(dataset_dir), tmp_path, progress=False)
    ck = load_checkpoint(tmp_path / "baseline.ckpt", "baseline")
    assert ck["iter"] == 3 and ck["done"]
    # Same run asked for more iterations: continues from 3, keeps the history.
    ck["done"] = False
    ck["config"]["train"]["baseline_iters"] = 6
    torch.save(ck, tmp_path / "baseline.ckpt")
    more = apply_overrides(cfg, ["train.baseline_iters=6"])
    train_segments("baseline", more, str(dataset_dir), tmp_path, progress=False)
    ck2 = load_checkpoint(tmp_path / "baseline.ckpt", "baseline")
    assert ck2["iter"] == 6 and [h["iter"] for h in ck2["history"]] == [3, 6]


def test_corrupt_or_mismatched_checkpoint_is_a_clear_error(tmp_path, trained_run):
    bad = tmp_path / "step1.ckpt"
    bad.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(CheckpointError, match=str(bad)):
        load_checkpoint(bad)
    torch.save({"hello": 1}, bad)
    with pytest.raises(CheckpointError, match="not a meshtalk-edge checkpoint"):
        load_checkpoint(bad)
    good = trained_run / "step1.ckpt"
    with pytest.raises(CheckpointError, match="'step1' checkpoint, expected 'step2'"):
        load_checkpoint(good, "step2")
    with pytest.raises(CheckpointError, match="heads=4 in the checkpoint, 8 requested"):
        load_checkpoint(good, "step1", apply_overrides(tiny(), ["model.heads=8"]))
    truncated = tmp_path / "trunc.ckpt"
    truncated.write_bytes(good.read_bytes()[:5000])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(truncated)


def _copy(dataset_dir, tmp_path):
    dst = tmp_path / "ds"
    shutil.copytree(dataset_dir, dst)
    return dst


def _edit_json(path, **changes):
    d = json.loads(path.read_text())
    d.update(changes)
    path.write_text(json.dumps(d))


def test_dataset_errors_name_the_file(dataset_dir, tmp_path, face):
    cfg = tiny()
    ds = _copy(dataset_dir, tmp_path)
    _edit_json(ds / "dataset.json", format_version=2)
    with pytest.raises(DatasetError, match=r"dataset.json: format_version 2"):
        Dataset(ds, "train", cfg, face)
    _edit_json(ds / "dataset.json", format_version=1, vertex_count=9409)
    with pytest.raises(DatasetError, match=r"dataset.json: vertex_count 9409"):
        Dataset(ds, "train", cfg, face)
    _edit_json(ds / "dataset.json", vertex_count=6706)
    seq = ds / "train" / json.loads((ds / "dataset.json").read_text())["splits"]["train"][0]
    w = (seq / "weights.f32").read_bytes()
    (seq / "weights.f32").write_bytes(w[:-8])
    with pytest.raises(DatasetError, match=r"weights.f32: .* is not T x 53"):
        Dataset(ds, "train", cfg, face)
    (seq / "weights.f32").write_bytes(w)
    (seq / "audio.wav").unlink()
    with pytest.raises(DatasetError, match=r"audio.wav: missing"):
        Dataset(ds, "train", cfg, face)
    (seq / "audio.wav").write_bytes(b"RIFFnonsense")
    with pytest.raises(DatasetError, match=r"audio.wav: not a readable PCM WAV"):
        Dataset(ds, "train", cfg, face)
    m = json.loads((ds / "masks.json").read_text())
    m["mouth"] = m["mouth"][:100]
    (ds / "masks.json").write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=r"masks.json: 'mouth' must have 6706"):
        Dataset(ds, "val", cfg, face)
    (ds / "dataset.json").unlink()
    with pytest.raises(DatasetError, match=r"dataset.json: missing"):
        Dataset(ds, "val", cfg, face)


def test_ddp_two_cpu_processes_gloo(dataset_dir, tmp_path):
    out = tmp_path / "ddp"
    # Debian's torchrun (torch 1.13 on Python 3.11) cannot start (its --redirects parsing
    # returns None), so the ranks are spawned by training.train --nproc 2 with
    # torch.multiprocessing; they set up the same env:// rendezvous torchrun would.
    cmd = [sys.executable, "-m", "training.train", "step1", "--nproc", "2", "--config", "tiny", "--data", str(dataset_dir),
           "--out", str(out), "--no-progress", "--device", "cpu",
           "--set", "train.step1_iters=4", "--set", "train.val_every=2",
           "--set", "train.ckpt_every=2", "--set", "train.val_batches=1",
           "--set", "train.threads=1", "--set", "train.batch=2"]
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    ck = load_checkpoint(out / "step1.ckpt", "step1")
    assert ck["iter"] == 4 and ck["done"]
    assert len(ck["rng"]["torch"]) == 2          # one RNG state per rank
    assert all(np.isfinite(h["val"]) for h in ck["history"])


def test_a_signal_to_the_launcher_ends_its_ranks(dataset_dir, tmp_path):
    # The recipe ends a stage with SIGTERM to `training.train`; its spawned ranks must end
    # with it (they once went on spinning in gloo, orphaned).
    out = tmp_path / "term"
    cmd = [sys.executable, "-m", "training.train", "step1", "--nproc", "2", "--config", "tiny",
           "--data", str(dataset_dir), "--out", str(out), "--no-progress", "--device", "cpu",
           "--set", "train.step1_iters=100000", "--set", "train.val_every=1000",
           "--set", "train.ckpt_every=2", "--set", "train.threads=1", "--set", "train.batch=2"]
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    launcher = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)

    def children():
        found = []
        for d in Path("/proc").iterdir():
            try:
                if d.name.isdigit() and f"PPid:\t{launcher.pid}\n" in (d / "status").read_text():
                    found.append(int(d.name))
            except OSError:
                pass
        return found
    try:
        deadline = time.time() + 120
        while not (out / "step1.ckpt").exists():   # both ranks are training
            assert launcher.poll() is None and time.time() < deadline, launcher.stderr.read()
            time.sleep(0.2)
        ranks = children()
        assert len(ranks) >= 2, ranks
        launcher.send_signal(signal.SIGTERM)
        assert launcher.wait(timeout=30) == 128 + signal.SIGTERM
        deadline = time.time() + 15
        while any(Path(f"/proc/{pid}").exists() for pid in ranks) and time.time() < deadline:
            time.sleep(0.1)
        assert not [pid for pid in ranks if Path(f"/proc/{pid}").exists()], "ranks outlived it"
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()


def test_the_recipes_ranks_share_the_batch_and_a_share_that_does_not_divide_is_refused():
    from training.recipe import rank_args
    cfg = tiny()                                   # batch 4
    assert rank_args(cfg, 1) == []
    assert rank_args(cfg, 2) == ["--nproc", "2", "--set", "train.batch=2"]
    for bad in (0, 3):
        with pytest.raises(ValueError, match=f"--nproc {bad}"):
            rank_args(cfg, bad)
    r = subprocess.run([sys.executable, "-m", "training.recipe", "--config", "tiny", "--out",
                        "/nonexistent/run", "--nproc", "3"], cwd=REPO, capture_output=True,
                       text=True, env=dict(os.environ, PYTHONPATH=str(REPO)), timeout=60)
    assert r.returncode == 2 and "does not divide train.batch=4" in r.stderr, r.stderr


def test_the_recipe_with_two_ranks_trains_every_stage_in_both(dataset_dir, tmp_path):
    from training.tests.conftest import FAST
    out = tmp_path / "ranks"
    cmd = [sys.executable, "-m", "training.recipe", "--config", "tiny", "--data",
           str(dataset_dir), "--out", str(out), "--no-progress", "--eval-sequences", "1",
           "--nproc", "2"]
    for s in FAST:
        if not s.startswith("train.threads"):
            cmd += ["--set", s.replace("12", "4").replace("=6", "=2")]
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    assert not (out / "baseline.out").exists()     # not beside: after step 2, in both ranks
    for stage in ("step1", "step2", "baseline"):
        ck = load_checkpoint(out / f"{stage}.ckpt", stage)
        assert ck["done"] and ck["config"]["train"]["batch"] == 2, stage
        assert len(ck["rng"]["torch"]) == 2, stage
    assert (out / "model_int8.pt").is_file() and (out / "eval.json").is_file()


def test_keep_freed_memory_keeps_large_blocks_mapped_for_reuse():
    """The allocator setting of training (env.keep_freed_memory): a freed 100 MB tensor's
    pages stay resident for the next iteration's tensors instead of going back to the kernel
    (run in a child process: the setting is process-wide)."""
    script = (
        "import sys, torch\n"
        "from training.env import keep_freed_memory\n"
        "def rss():\n"
        "    return int(open('/proc/self/statm').read().split()[1]) * 4096 / 2**20\n"
        "if sys.argv[1] == 'keep':\n"
        "    assert keep_freed_memory()\n"
        "x = torch.ones(25 * 2**20)\n"
        "before = rss()\n"
        "del x\n"
        "print(before - rss())\n")
    released = {}
    for mode in ("keep", "default"):
        out = subprocess.run([sys.executable, "-c", script, mode], check=True, text=True,
                             capture_output=True, cwd=str(REPO)).stdout
        released[mode] = float(out.strip().splitlines()[-1])
    assert released["default"] > 90      # glibc unmaps a block this large when it is freed
    assert released["keep"] < 10         # kept mapped for reuse


def test_terminating_the_recipe_ends_its_running_stage(dataset_dir, tmp_path):
    """SIGTERM to the recipe (timeout, systemd) must not leave its training stage running on
    and writing checkpoints into the run folder."""
    import signal
    import time
    env = dict(os.environ, PYTHONPATH=str(REPO))
    recipe = subprocess.Popen(
        [sys.executable, "-m", "training.recipe", "--config", "tiny", "--data", str(dataset_dir),
         "--out", str(tmp_path / "run"), "--no-progress", "--set", "train.step1_iters=100000"],
        env=env, cwd=str(REPO), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def children():
        out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(recipe.pid)], text=True,
                             capture_output=True).stdout
        return [int(x) for x in out.split()]
    # With 2 or more cores the baseline trains beside step 1: both must end.
    expected = 2 if (os.cpu_count() or 1) >= 2 else 1   # train.threads=0: every core
    deadline = time.time() + 60
    while len(children()) < expected and time.time() < deadline:
        time.sleep(0.1)
    stage = children()
    assert len(stage) == expected, f"the recipe started {len(stage)} stages"
    recipe.send_signal(signal.SIGTERM)
    assert recipe.wait(timeout=60) == 128 + signal.SIGTERM
    for pid in stage:
        assert not os.path.exists(f"/proc/{pid}") or \
            open(f"/proc/{pid}/stat").read().split()[2] == "Z", f"stage {pid} still runs"


def test_training_segments_are_augmented_reproducibly_and_validation_ones_are_not(dataset_dir,
                                                                                  face):
    cfg = tiny()
    ds = Dataset(dataset_dir, "train", cfg, face)
    plain = SegmentSampler(ds, cfg, 7).batch(3)
    a = SegmentSampler(ds, cfg, 7, augment=True).batch(3)
    b = SegmentSampler(ds, cfg, 7, augment=True).batch(3)
    assert torch.equal(a["mel"], b["mel"])
    assert torch.equal(a["meshes"], plain["meshes"])  # the same segments
    assert not torch.allclose(a["mel"], plain["mel"])
    off = apply_overrides(cfg, ["train.aug_warp=0", "train.aug_gain_db=0",
                                "train.aug_wave=false"])
    assert torch.equal(SegmentSampler(ds, off, 7, augment=True).batch(3)["mel"], plain["mel"])


@pytest.fixture(scope="module")
def other_dataset(tmp_path_factory, face):
    """Other people (another seed) of the same face model."""
    from training.tests.fixture_data import write_dataset
    return write_dataset(tmp_path_factory.mktemp("ds2") / "dataset", seed=4,
                         counts=(2, 1, 1), sentences=2, face=face)


def test_joined_people_stay_other_people(dataset_dir, other_dataset, face):
    cfg = tiny()
    sut = Dataset(dataset_dir, "train", cfg, face)
    other = Dataset(other_dataset, "train", cfg, face)
    n = len(sut)
    sut.join(other)
    assert len(sut) == n + len(other)
    ours = {s.identity_id for s in sut.sequences[:n]}
    theirs = {s.identity_id for s in sut.sequences[n:]}
    assert ours.isdisjoint(theirs)
    # Both datasets number their people from 0; person 0 of the other is another face.
    assert {s.identity_id for s in other.sequences} & {s.identity_id for s in
                                                        sut.sequences[:n]}
    assert not torch.allclose(sut.template(0), sut.template(n))
    assert torch.equal(sut.template(n), other.template(0))
    assert torch.equal(sut.meshes(n + 1), other.meshes(1))


def test_step1_fine_tunes_a_finished_model_on_more_people(dataset_dir, other_dataset,
                                                           trained_run, fast_cfg, tmp_path):
    init = load_checkpoint(trained_run / "step1.ckpt", "step1")
    cfg = apply_overrides(fast_cfg, ["train.step1_iters=4", "train.val_every=2"])
    train_segments("step1", cfg, str(dataset_dir), tmp_path, progress=False,
                   extra_data=[str(other_dataset)], init_from=str(trained_run / "step1.ckpt"))
    sut = load_checkpoint(tmp_path / "step1.ckpt", "step1")
    assert sut["done"] and sut["iter"] == 4
    assert sut["init_from"]["path"] == str(trained_run / "step1.ckpt")
    assert sut["init_from"]["iter"] == init["iter"]
    assert [Path(d["root"]) for d in sut["data"]["joined"]] == [dataset_dir, other_dataset]
    # The normalisation comes from the fine-tuned model, not from the joined data.
    for k in ("vertex_mean", "vertex_std", "expr_mean", "audio.mel_mean"):
        assert torch.equal(sut["model"][k], init["model"][k]), k
    moved = [k for k in init["model"] if init["model"][k].is_floating_point()
             and not torch.equal(init["model"][k], sut["model"][k])]
    assert moved   # it trained


def test_fine_tuning_refuses_an_unfinished_model_or_step2(dataset_dir, trained_run, tmp_path,
                                                          capsys):
    from training.train import main
    ck = load_checkpoint(trained_run / "step1.ckpt", "step1")
    ck["done"] = False
    save_checkpoint(tmp_path / "half.ckpt", ck)
    rc = main(["step1", "--config", "tiny", "--data", str(dataset_dir), "--out",
               str(tmp_path / "run"), "--init-from", str(tmp_path / "half.ckpt")])
    assert rc == 2
    assert f"{tmp_path / 'half.ckpt'}: not finished" in capsys.readouterr().err
    assert not (tmp_path / "run" / "step1.ckpt").exists()
    rc = main(["step2", "--config", "tiny", "--data", str(dataset_dir), "--out",
               str(tmp_path / "run"), "--init-from", str(trained_run / "step1.ckpt")])
    assert rc == 2
    assert "--init-from is for step 1 and the baseline" in capsys.readouterr().err
