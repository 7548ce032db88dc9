"""Training: step 1 (latent space, cross-modality loss), step 2 (context model) and the
regression baseline. Paper §3.1-3.2; MESHTALK.md "Training". The stage drivers and the
command line; checkpoints are checkpoint.py's, the process environment env.py's, the losses
losses.py's and the loop loop.py's.

  /usr/bin/python3 -m training.train step1    --config tiny --data DATASET --out RUN
  /usr/bin/python3 -m training.train step2    --config tiny --data DATASET --out RUN
  /usr/bin/python3 -m training.train baseline --config tiny --data DATASET --out RUN
  torchrun --nproc_per_node=2 -m training.train step1 ...     (DistributedDataParallel)

Checkpoints RUN/step1.ckpt, RUN/step2.ckpt, RUN/baseline.ckpt are written every
`ckpt_every` iterations and at the end; running the same command again resumes from them
(a finished stage is skipped; --restart starts over). Losses go to a tqdm bar and to
RUN/<stage>.log.jsonl (with validation losses every `val_every` iterations).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.distributed as dist
from torch import Tensor
from tqdm import tqdm

from .augment import POSTROLL, apply_plan, check_config, draw_plan
from .checkpoint import CheckpointError, load_checkpoint, load_state, save_checkpoint
from .config import Config, apply_overrides, get_config
from .data import Dataset, SegmentSampler, babble_sources, vertex_stats
from .env import Env, seed_everything
from .facemodel import FaceModel
from .losses import STEP1_NAMES, BaselineLoss, Step1Loss, Step2Loss
from .loop import resume_checkpoint, data_description, param_groups, run_loop
from .mel import augment_log_mel, log_mel
from .model import MeshTalk, RegressionBaseline

# ---------------------------------------------------------------------------------------
# Stages
def _segment_batches(env, sampler, cfg):
    dev = env.device

    def nxt():
        b = sampler.batch(cfg.train.batch)
        return (b["mel"].to(dev), b["mel_end"].to(dev), b["meshes"].to(dev),
                b["template"].to(dev))
    return nxt


def _segment_val(env, loss_mod, val_sampler, cfg):
    rng = np.random.default_rng(cfg.train.seed + 12345)
    batches = [val_sampler.batch(cfg.train.batch, rng) for _ in range(cfg.train.val_batches)]
    dev = env.device

    def val():
        loss_mod.eval()
        with torch.no_grad():
            vals = [float(loss_mod(b["mel"].to(dev), b["mel_end"].to(dev), b["meshes"].to(dev),
                                   b["template"].to(dev), True)[0]) for b in batches]
        loss_mod.train()
        return float(np.mean(vals))
    return val


def train_segments(stage: str, cfg: Config, data: str, out: Path, facekit=None, device=None,
                   restart=False, progress=True, extra_data: Sequence[str] = (),
                   init_from: Optional[str] = None) -> Path:
    """step1 or baseline, on the train split of `data` and of every dataset in `extra_data`
    (their val and test splits are not used; validation is `data`'s). With `init_from` (a
    finished checkpoint of the same stage and model config) the weights, including the
    vertex and mel normalisation, start from that checkpoint's instead of from scratch; the
    optimizer and the iteration count start afresh (fine-tuning)."""
    out.mkdir(parents=True, exist_ok=True)
    env = Env(device, cfg.train.threads)
    seed_everything(cfg.train.seed, env.rank)
    ck = resume_checkpoint(out, stage, cfg, restart)
    if ck is not None and ck.get("done"):
        if env.main:
            print(f"{out / (stage + '.ckpt')}: already finished, skipping (--restart to redo)")
        return out / f"{stage}.ckpt"
    # The model to fine-tune, checked before the minutes of loading data; a resumed
    # fine-tuning has its weights in ck and the record of where they came from.
    init, init_record = None, (ck or {}).get("init_from")
    if init_from is not None and ck is None:
        init = load_checkpoint(init_from, stage, cfg)
        if not init.get("done"):
            raise CheckpointError(f"{init_from}: not finished ({init['iter']} iterations), "
                                  f"not a model to fine-tune")
        init_record = {"path": str(init_from), "iter": init["iter"], "data": init.get("data"),
                       "history": init.get("history", [])}
    face = FaceModel(facekit, cfg.model.vertex_count)
    # The waveforms stay in memory (int16) for the sampler's waveform augmentation, whose
    # settings are checked before the minutes of loading.
    keep = bool(cfg.train.aug_wave)
    if keep:
        check_config(cfg.train)
    train_ds = Dataset(data, "train", cfg, face, progress=progress and env.main, keep_audio=keep)
    more = [data_description(train_ds)]
    for d in extra_data:
        ds = Dataset(d, "train", cfg, face, progress=progress and env.main, keep_audio=keep)
        more.append(data_description(ds))
        train_ds.join(ds)
    val_ds = Dataset(data, "val", cfg, face, progress=progress and env.main)
    model = MeshTalk(cfg) if stage == "step1" else RegressionBaseline(cfg)
    if ck is not None:
        load_state(model, ck["model"], out / f"{stage}.ckpt")
    elif init is not None:
        load_state(model, init["model"], init_from)
        init = None   # its optimizer state and the rest are not needed while training
    else:
        mean, std = vertex_stats(train_ds, cfg.train.stats_frames, cfg.train.seed)
        model.vertex_mean.copy_(mean)
        model.vertex_std.copy_(std)
        if stage == "step1":
            emean, estd = vertex_stats(train_ds, cfg.train.stats_frames, cfg.train.seed,
                                       displacement=True)
            model.expr_mean.copy_(emean)
            model.expr_std.copy_(estd)
        mel = torch.cat([q.mel for q in train_ds.sequences])
        model.audio.mel_mean.copy_(mel.mean(0))
        model.audio.mel_std.copy_(mel.std(0).clamp_min(1e-3))
    model.to(env.device)
    if stage == "step1":
        loss_mod = Step1Loss(model, train_ds.masks, cfg)
        names = STEP1_NAMES
        iters = cfg.train.step1_iters
    else:
        loss_mod = BaselineLoss(model, train_ds.masks, cfg)
        names = ["rec", "mouth"]
        iters = cfg.train.baseline_iters
    sampler = SegmentSampler(train_ds, cfg, cfg.train.seed, env.rank, env.world, augment=True)
    val_sampler = SegmentSampler(val_ds, cfg, cfg.train.seed)
    params = param_groups(loss_mod, cfg)

    def extra():
        desc = data_description(train_ds)
        if extra_data:
            desc["joined"] = more   # each dataset joined; the split counts above are --data's
        e = {"model": {k: v.cpu() for k, v in model.state_dict().items()},
             "data": desc, "fingerprint": face.fingerprint}
        if init_record is not None:
            e["init_from"] = init_record
        return e
    res = run_loop(env, stage, cfg, out, loss_mod, params, iters,
                   _segment_batches(env, sampler, cfg),
                   _segment_val(env, loss_mod, val_sampler, cfg), names, extra, ck, progress,
                   sampler.rng)
    if env.main:
        print(f"{stage}: {iters} iterations in {res['seconds']:.1f} s -> {out / (stage + '.ckpt')}")
    return out / f"{stage}.ckpt"


@torch.no_grad()
def encode_dataset(model: MeshTalk, ds: Dataset, cfg: Config, progress=True
                   ) -> List[Tuple[Tensor, Tensor]]:
    """(argmax codes [T, H], audio codes [T, A]) of every sequence, frozen step-1 model."""
    model.eval()
    out = []
    for i in tqdm(range(len(ds)), desc=f"encode {ds.split}", disable=not progress,
                  leave=False):
        s = ds.sequences[i]
        a = model.audio_codes(s.mel, s.frames)
        c = model.encode(ds.meshes(i), a, ds.template(i))
        out.append((c, a))
    return out


@torch.no_grad()
def augmented_audio_codes(model: MeshTalk, ds: Dataset, cfg: Config, variant: int,
                          progress=True, first: int = 0) -> List[Tensor]:
    """Audio codes [T, A] of every sequence of ds with its audio augmented as in step 1:
    the waveform effects of cfg.train.aug_wave (augment.draw_plan and apply_plan on the
    whole sequence, without speed, which would change the frame count the codes to predict
    are aligned with; babble from ds's other sequences), then mel.augment_log_mel
    (aug_warp, aug_gain_db). The values of sequence i in variant k are drawn from generator
    [seed + 3, k, first + i], whichever rank or process encodes it (`first`: the number of
    ds's first sequence among all of step 2's training sets); the vocal tract factor and
    level first, so that with aug_wave false the codes are those of the mel-only variants."""
    model.eval()
    t = cfg.train
    if t.aug_wave:
        check_config(t)
        ds.ensure_audio()
    voices: Dict = {}
    out = []
    for i in tqdm(range(len(ds)), desc=f"encode {ds.split} audio variant {variant}",
                  disable=not progress, leave=False):
        r = np.random.default_rng([t.seed + 3, variant, first + i])
        alpha = float(r.uniform(1 - t.aug_warp, 1 + t.aug_warp))
        gain = float(r.uniform(-t.aug_gain_db, t.aug_gain_db))
        s = ds.sequences[i]
        mel = s.mel
        plan = draw_plan(r, t, allow_speed=False, babble_ok=len(ds) > 1)
        if plan is not None:
            x = s.audio.astype(np.float32) / 32768.0
            pre = plan.preroll(cfg.mel.sample_rate)
            y = apply_plan(plan, np.concatenate([np.zeros(pre, np.float32), x,
                                                 np.zeros(POSTROLL, np.float32)]),
                           babble_sources(ds, i, voices) if plan.noise == "babble" else (),
                           s.speech_power, cfg.mel.sample_rate)[pre: pre + x.shape[0]]
            mel = log_mel(y, cfg.mel)
        out.append(model.audio_codes(augment_log_mel(mel, alpha, gain, cfg.mel), s.frames))
    return out


def _ppl(ce: float) -> float:
    """exp(ce), inf where that overflows (a diverged run's CE is in the thousands)."""
    return math.exp(ce) if ce < 700 else float("inf")


def keep_best_context(path: Path, cfg: Config) -> Optional[Dict]:
    """With train.ctx_keep_best, makes the finished step-2 checkpoint's model carry the
    context model of the lowest validation cross-entropy (saved beside it as `best_context`).
    Idempotent: returns what was kept ({"iter", "val"}), None when nothing is to be done."""
    if not cfg.train.ctx_keep_best:
        return None
    ck = load_checkpoint(path, "step2", cfg)
    if not ck.get("done") or ck.get("best_context") is None:
        return None
    if ck.get("kept") is not None:
        return ck["kept"]
    model = dict(ck["model"])
    for k, v in ck["best_context"].items():
        model["context." + k] = v
    ck["model"] = model
    ck["kept"] = {"iter": ck["best_iter"], "val": ck["best_val"]}
    save_checkpoint(path, ck)
    return ck["kept"]


def train_step2(cfg: Config, data: str, out: Path, facekit=None, device=None, restart=False,
                progress=True, extra_data: Sequence[str] = ()) -> Path:
    """Step 2 on the train split of `data` and of every dataset in `extra_data` (more people
    for the context model than step 1 saw: the frozen step-1 encoder labels them; their val and
    test splits are not used). Validation is `data`'s val split."""
    out.mkdir(parents=True, exist_ok=True)
    env = Env(device, cfg.train.threads)
    seed_everything(cfg.train.seed + 1, env.rank)
    ck = resume_checkpoint(out, "step2", cfg, restart)
    if ck is not None and ck.get("done"):
        if env.main:
            keep_best_context(out / "step2.ckpt", cfg)   # a run stopped just before it
            print(f"{out / 'step2.ckpt'}: already finished, skipping (--restart to redo)")
        return out / "step2.ckpt"
    s1 = load_checkpoint(out / "step1.ckpt", "step1", cfg)
    if not s1.get("done"):
        raise CheckpointError(f"{out / 'step1.ckpt'}: step 1 has not finished "
                              f"({s1['iter']} of {cfg.train.step1_iters} iterations)")
    model = MeshTalk(cfg)
    load_state(model, (ck or s1)["model"], out / ("step2.ckpt" if ck else "step1.ckpt"))
    face = FaceModel(facekit, cfg.model.vertex_count)
    train_ds = Dataset(data, "train", cfg, face, progress=progress and env.main)
    more_ds = [Dataset(d, "train", cfg, face, progress=progress and env.main)
               for d in extra_data]
    val_ds = Dataset(data, "val", cfg, face, progress=progress and env.main)
    # Step 2 uses the frozen step-1 encoder's argmax codes (paper §3.2).
    train_sets = [train_ds] + more_ds
    train_codes = [x for d in train_sets for x in encode_dataset(model, d, cfg,
                                                                 progress and env.main)]
    val_codes = encode_dataset(model, val_ds, cfg, progress and env.main)
    # Augmented audio (train.ctx_aug_variants): rank r of N encodes variants r+1, r+1+N, ...
    # (all of them when there are fewer variants than ranks).
    n_aug = cfg.train.ctx_aug_variants
    mine = [k for k in range(1, n_aug + 1) if (k - 1) % env.world == env.rank] \
        or list(range(1, n_aug + 1))
    firsts = np.cumsum([0] + [len(d) for d in train_sets])   # global sequence numbers
    aug_codes = [[x for d, f in zip(train_sets, firsts)
                  for x in augmented_audio_codes(model, d, cfg, k, progress and env.main, int(f))]
                 for k in (mine if n_aug > 0 else [])]
    ctx = model.context
    ctx.train()
    loss_mod = Step2Loss(ctx, cfg.train.ctx_code_noise)
    rng = np.random.default_rng([cfg.train.seed + 2, env.rank])
    warm = 1 + sum(cfg.model.ctx_dilations)   # context receptive field in frames
    seg = cfg.train.ctx_segment
    dev = env.device

    def make(items, crop_rng):
        lens = [min(seg, c.shape[0]) for c, _ in items]
        tmax = max(lens)
        b = len(items)
        h, a = cfg.model.heads, cfg.model.audio_code
        codes = torch.zeros(b, tmax, h, dtype=torch.long)
        audio = torch.zeros(b, tmax, a)
        mask = torch.zeros(b, tmax)
        for k, ((c, au), n) in enumerate(zip(items, lens)):
            t0 = 0 if crop_rng is None else int(crop_rng.integers(0, c.shape[0] - n + 1))
            codes[k, :n], audio[k, :n] = c[t0:t0 + n], au[t0:t0 + n]
            mask[k, :n] = 1
            if t0 > 0:   # history before the crop is unknown: no loss until it is filled
                mask[k, :min(warm, n)] = 0
        return codes.to(dev), audio.to(dev), mask.to(dev)

    # The iterations done so far: run_loop draws one batch per iteration and validates after
    # the iteration's step.
    done = {"iter": ck["iter"] if ck is not None else 0}

    def nxt():
        done["iter"] += 1
        idx = rng.integers(0, len(train_codes), size=cfg.train.batch)
        items = []
        for i in idx:
            c, a = train_codes[i]
            if aug_codes and rng.random() >= 1.0 / (n_aug + 1):   # the clean audio 1 in n+1
                a = aug_codes[int(rng.integers(0, len(aug_codes)))][i]
            items.append((c, a))
        return make(items, rng)

    val_items = [make([v], None) for v in val_codes]
    # The lowest validation CE so far and its context model (train.ctx_keep_best); every rank
    # validates on the whole split, so all agree.
    best = {"val": float("inf"), "iter": 0, "state": None}
    if ck is not None and ck.get("best_context") is not None:
        best.update(val=ck["best_val"], iter=ck["best_iter"], state=ck["best_context"])

    def val():
        loss_mod.eval()
        with torch.no_grad():
            tot, n = 0.0, 0.0
            for c, a, m in val_items:
                tot += float(loss_mod(c, a, m)[0]) * float(m.sum())
                n += float(m.sum())
        loss_mod.train()
        v = tot / max(n, 1.0)
        if cfg.train.ctx_keep_best and v < best["val"]:
            best.update(val=v, iter=done["iter"],
                        state={k: t.detach().cpu().clone() for k, t in ctx.state_dict().items()})
        return v

    def extra():
        desc = data_description(train_ds)
        if more_ds:
            desc["step2_more_train"] = [data_description(d) for d in more_ds]
        e = {"model": {k: v.cpu() for k, v in model.state_dict().items()},
             "data": desc, "fingerprint": face.fingerprint,
             "step1": s1.get("history", [])}
        if best["state"] is not None:
            e.update(best_context=best["state"], best_val=best["val"], best_iter=best["iter"])
        return e
    res = run_loop(env, "step2", cfg, out, loss_mod, list(ctx.parameters()),
                   cfg.train.step2_iters, nxt, val, ["ce"], extra, ck, progress, rng)
    if env.main:
        v = res["history"][-1]["val"] if res["history"] else float("nan")
        print(f"step2: {cfg.train.step2_iters} iterations in {res['seconds']:.1f} s, val CE "
              f"{v:.4f} (perplexity {_ppl(v):.3f}) -> {out / 'step2.ckpt'}")
        kept = keep_best_context(out / "step2.ckpt", cfg)
        if kept is not None:
            print(f"step2: kept the context model of iteration {kept['iter']} (val CE "
                  f"{kept['val']:.4f}, perplexity {_ppl(kept['val']):.3f})")
    env.barrier()
    return out / "step2.ckpt"


def config_from_args(args) -> Config:
    cfg = get_config(args.config)
    return apply_overrides(cfg, args.set)


def add_common(p: argparse.ArgumentParser):
    p.add_argument("--config", default="default", help="tiny | default")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a config value, e.g. train.step1_iters=100")
    p.add_argument("--facekit", default=None, help="face model folder (default: $MT_FACEKIT "
                   "or the repository's ../shared/facekit)")
    p.add_argument("--device", default=None, choices=["cpu", "cuda"])


def _free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawned(rank: int, world: int, port: int, argv: List[str]) -> None:
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    rc = main(argv)
    if rc:
        sys.exit(rc)


def spawn(nproc: int, argv: List[str]) -> int:
    """Launches nproc ranks on this machine (gloo on CPU, nccl on CUDA); what torchrun
    --standalone --nproc_per_node=N does. (Debian's torchrun 1.13 fails under Python 3.11
    in its stream-redirect parsing, so this is the tested launcher here.)"""
    import torch.multiprocessing as mp
    from training import train as this   # importable name for the spawned processes
    ctx = mp.start_processes(this._spawned, args=(nproc, _free_port(), argv), nprocs=nproc,
                             join=False, start_method="spawn")

    # A signal that ends this launcher (the recipe's SIGTERM, a closed terminal) ends its ranks
    # too. Left running, they would go on writing the checkpoints a restarted run reads, and
    # hold the CPU: two orphaned ranks once spun in gloo beside the real-time tests.
    def end(signum, _frame):
        raise SystemExit(128 + signum)
    previous = {sig: signal.signal(sig, end) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        while not ctx.join():
            pass
    except mp.ProcessRaisedException as e:
        print(f"error: a rank failed: {e}", file=sys.stderr)
        return 1
    except mp.ProcessExitedException as e:
        print(f"error: a rank exited: {e}", file=sys.stderr)
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        for proc in ctx.processes:
            if proc.is_alive():
                proc.terminate()
        for proc in ctx.processes:
            proc.join(10)
            if proc.is_alive():
                proc.kill()
                proc.join()
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("stage", choices=["step1", "step2", "baseline"])
    p.add_argument("--data", required=True, help="dataset folder (with dataset.json)")
    p.add_argument("--out", required=True, help="run folder for checkpoints and logs")
    p.add_argument("--restart", action="store_true", help="ignore existing checkpoints")
    p.add_argument("--more-train", action="append", default=[], metavar="DATASET",
                   help="this dataset's train split joins the training sequences (more "
                        "people; repeatable; validation stays --data's)")
    p.add_argument("--init-from", default=None, metavar="CKPT",
                   help="step 1 or baseline: start from this finished checkpoint's weights "
                        "(fine-tuning; fresh optimizer, iterations from 0)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--nproc", type=int, default=1,
                   help="data-parallel processes on this machine (spawned here with "
                        "torch.multiprocessing; torchrun works too where it runs)")
    add_common(p)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = p.parse_args(argv)
    if args.nproc > 1 and "WORLD_SIZE" not in os.environ:
        return spawn(args.nproc, argv + ["--nproc", "1"])
    cfg = config_from_args(args)
    out = Path(args.out)
    kw = dict(facekit=args.facekit, device=args.device, restart=args.restart,
              progress=not args.no_progress)
    try:
        if args.stage == "step2":
            if args.init_from:
                raise ValueError("--init-from is for step 1 and the baseline (step 2 starts "
                                 "from the run's step1.ckpt)")
            train_step2(cfg, args.data, out, extra_data=args.more_train, **kw)
        else:
            train_segments(args.stage, cfg, args.data, out, extra_data=args.more_train,
                           init_from=args.init_from, **kw)
    except (CheckpointError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
