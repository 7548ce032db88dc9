"""Training: step 1 (latent space, cross-modality loss), step 2 (context model) and the
regression baseline. Paper §3.1-3.2; MESHTALK.md "Training".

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
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch import Tensor, nn
from tqdm import tqdm

from .config import Config, apply_overrides, get_config
from .data import Dataset, SegmentSampler, babble_sources, sequence_mel, vertex_stats
from .facemodel import FaceModel
from .augment import POSTROLL, apply_plan, check_config, draw_plan
from .mel import augment_log_mel, log_mel
from .model import MeshTalk, RegressionBaseline, gumbel_softmax_st

CKPT_MAGIC = "meshtalk-edge-checkpoint"
CKPT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint file is corrupt, of another kind, or does not match the config/data."""


# ---------------------------------------------------------------------------------------
# Checkpoints
def save_checkpoint(path: Path, payload: Dict) -> None:
    payload = dict(payload, magic=CKPT_MAGIC, version=CKPT_VERSION)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load_checkpoint(path, kind: Optional[str] = None, cfg: Optional[Config] = None) -> Dict:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint missing")
    try:
        ck = torch.load(path, map_location="cpu")
    except Exception as e:  # pickle/zip errors of every kind
        raise CheckpointError(f"{path}: corrupt or not a checkpoint ({type(e).__name__}: "
                              f"{e})") from e
    if not isinstance(ck, dict) or ck.get("magic") != CKPT_MAGIC:
        raise CheckpointError(f"{path}: not a meshtalk-edge checkpoint")
    if ck.get("version") != CKPT_VERSION:
        raise CheckpointError(f"{path}: checkpoint version {ck.get('version')}, this code "
                              f"reads {CKPT_VERSION}")
    if kind is not None and ck.get("kind") != kind:
        raise CheckpointError(f"{path}: a '{ck.get('kind')}' checkpoint, expected '{kind}'")
    if cfg is not None:
        theirs = ck["config"]["model"]
        ours = cfg.to_dict()["model"]
        diff = [k for k in ours if theirs.get(k) != ours[k]]
        if diff:
            k = diff[0]
            raise CheckpointError(f"{path}: model config differs: {k}={theirs.get(k)!r} in the "
                                  f"checkpoint, {ours[k]!r} requested")
    return ck


def load_state(module: nn.Module, state: Dict, path) -> None:
    try:
        module.load_state_dict(state)
    except RuntimeError as e:
        raise CheckpointError(f"{path}: weights do not fit the model ({str(e)[:300]})") from e


# ---------------------------------------------------------------------------------------
# Distributed / device
def set_threads(n: int) -> None:
    """torch's intra-op threads and OpenBLAS's: Debian's torch calls OpenBLAS (through
    libblas.so.3), whose own thread pool torch.set_num_threads does not reach; left at one
    thread per core it fights the other ranks and processes (a 256x20118x512 matmul: 209 ms
    with one OpenBLAS thread, 282 ms with two, on a busy 2-core machine)."""
    torch.set_num_threads(n)
    import ctypes
    for name in (None, "libopenblas.so.0"):
        try:
            ctypes.CDLL(name).openblas_set_num_threads(n)
            return
        except (OSError, AttributeError):
            continue


def keep_freed_memory() -> bool:
    """Makes glibc's malloc keep freed memory for reuse instead of returning it to the kernel.
    A step-1 batch of the default config makes tensors of 62 MB ([3, B, T, V, 3] floats),
    above malloc's mmap threshold (32 MB at most), so every such tensor was a fresh mmap whose
    15,000 pages each faulted on first touch: 130 ms for an element-wise op that takes 2 ms in
    memory already mapped. Without mmap for large blocks and without trimming, they come from
    the heap that the previous iteration freed: 3.2 -> 1.6 s per iteration (2 threads, this
    machine). Returns False where the C library is not glibc (nothing changes)."""
    import ctypes
    try:
        libc = ctypes.CDLL("libc.so.6")
        m_trim_threshold, m_mmap_max = -1, -4   # glibc's malloc.h
        return bool(libc.mallopt(m_mmap_max, 0)) and bool(libc.mallopt(m_trim_threshold,
                                                                       2**31 - 1))
    except (OSError, AttributeError):
        return False


class Env:
    def __init__(self, device: Optional[str], threads: int):
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local = int(os.environ.get("LOCAL_RANK", "0"))
        if device is None:
            device = "cuda" if torch.cuda.is_available() else "cpu"
        self.device = torch.device(f"cuda:{self.local}" if device == "cuda" else device)
        if self.world > 1 and not dist.is_initialized():
            dist.init_process_group("nccl" if self.device.type == "cuda" else "gloo")
        if self.device.type == "cuda":
            torch.cuda.set_device(self.device)
        n = threads or max(1, (os.cpu_count() or 1) // self.world)
        set_threads(n)
        if self.device.type == "cpu":
            keep_freed_memory()

    @property
    def main(self) -> bool:
        return self.rank == 0

    def wrap(self, module: nn.Module) -> nn.Module:
        module.to(self.device)
        if self.world > 1:
            return nn.parallel.DistributedDataParallel(
                module, device_ids=[self.local] if self.device.type == "cuda" else None)
        return module

    def mean(self, x: float) -> float:
        if self.world == 1:
            return x
        t = torch.tensor([x], dtype=torch.float64)
        dist.all_reduce(t)
        return float(t) / self.world

    def barrier(self):
        if self.world > 1:
            dist.barrier()


def seed_everything(seed: int, rank: int) -> None:
    torch.manual_seed(seed * 1000 + rank)
    np.random.seed((seed * 1000 + rank) % 2**32)


# ---------------------------------------------------------------------------------------
# Losses
def region_weights(mask: Tensor, low: float) -> Tensor:
    return low + (1.0 - low) * mask.clamp(0, 1)


def weighted_mse(pred: Tensor, gt: Tensor, w: Tensor) -> Tensor:
    """Mean over frames of sum_v w_v |pred_v - gt_v|^2 / sum_v w_v  (mm^2)."""
    d = ((pred - gt) ** 2).sum(-1)                                 # [..., V]
    return (d * w).sum(-1).mean() / w.sum()


class Step1Loss(nn.Module):
    """Step 1 (paper §3.1, eq. 3): L = L_xMod(mouth) + L_xMod(upper face) + L_eyelid +
    L_recon (release). The audio and expression encoders run once per segment; the three
    decodes (reconstruction, audio->mouth, expression->upper face) share one decoder call
    and one template encoding per segment."""

    def __init__(self, model: MeshTalk, masks: Dict[str, Tensor], cfg: Config):
        super().__init__()
        self.audio, self.expr, self.fusion, self.decoder = (model.audio, model.expr,
                                                            model.fusion, model.decoder)
        self.register_buffer("mean", model.vertex_mean.clone())
        self.register_buffer("std", model.vertex_std.clone())
        self.register_buffer("emean", model.expr_mean.clone())
        self.register_buffer("estd", model.expr_std.clone())
        low = cfg.train.region_low
        self.register_buffer("w_mouth", region_weights(masks["mouth"], low))
        self.register_buffer("w_upper", region_weights(masks["upper_face"],
                                                       cfg.train.upper_low))
        self.register_buffer("w_eyelid", (masks["eyelids"] > 0.5).float())
        # Region normalisation. Each term's value when predicting the static mean
        # displacement is sum_v w_v |expr_std_v|^2 / sum_v w_v. On the narrow face the mouth
        # holds ~96 % of the motion variance and the eyelids ~1 % (rec 2.24, eyelid 0.24
        # mm^2 per vertex), so with plain mm^2 terms the eyelids' and brows' gradient is
        # drowned by the mouth's and the upper face is never learnt. With region_norm each
        # term is scaled by max(1, base(rec) / base(term)) (narrow face: mouth 1, upper face
        # 4.86, eyelids 5.20), so the upper-face and eyelid terms start as large as rec.
        var = self.estd.square().sum(-1)                     # [V] mm^2
        base = lambda w: float((var * w).sum() / w.sum().clamp_min(1e-12))  # noqa: E731
        b_rec = base(torch.ones_like(var))
        scale = [1.0, 1.0, 1.0]
        if cfg.train.region_norm:
            # Only up-weights: the mouth term (base above rec's) keeps 1, else the lips
            # get worse (measured, 600 it.: lip 3.2 -> 4.1 mm with the mouth at 0.67).
            scale = [max(1.0, b_rec / max(base(w), 1e-12))
                     for w in (self.w_mouth, self.w_upper, self.w_eyelid)]
        self.register_buffer("region_scale", torch.tensor(scale), persistent=False)
        self.tau = cfg.train.gumbel_tau
        self.noise = cfg.train.gumbel_noise
        self.tr = cfg.train
        self.v = cfg.model.vertex_count
        self.heads, self.classes = cfg.model.heads, cfg.model.classes
        # Code usage of the reconstruction branch's argmax codes: running histogram per head
        # (decay 0.95 per iteration), for the progress bar and the log.
        self.register_buffer("usage", torch.zeros(self.heads, self.classes), persistent=False)

    def set_iter(self, it: int, iters: int) -> None:
        ramp = self.tr.gumbel_anneal * iters
        self.noise = self.tr.gumbel_noise * (min(1.0, it / ramp) if ramp > 0 else 1.0)

    def usage_stats(self) -> Dict:
        """Per head: codes with > 1 % of the recent argmax codes, and the perplexity
        exp(entropy) of their distribution."""
        p = self.usage / self.usage.sum(-1, keepdim=True).clamp_min(1e-12)
        ent = -(p * p.clamp_min(1e-12).log()).sum(-1)
        return {"codes_used": [int(x) for x in (p > 0.01).sum(-1)],
                "code_perplexity": [round(float(x), 2) for x in ent.exp()]}

    def norm(self, x):
        return ((x - self.mean) / self.std).flatten(-2)

    def forward(self, mel, ends, meshes, template, hard: bool = False):
        b, t = meshes.shape[:2]
        ea = self.audio.codes(mel, ends)                      # [B, T, A]   once
        # Expression input: normalised displacement from the person's template.
        xin = (((meshes - template.unsqueeze(1)) - self.emean) / self.estd).flatten(-2)
        ex = self.expr(xin)                                   # [B, T, E]   once
        perm = torch.roll(torch.arange(b, device=mel.device), 1)
        logp = torch.cat([self.fusion(ex, ea),                # reconstruction
                          self.fusion(ex[perm], ea),          # correct audio, other expr
                          self.fusion(ex, ea[perm])], 0)      # correct expr, other audio
        if self.training:
            with torch.no_grad():
                c = logp[:b].argmax(-1).reshape(-1, self.heads)           # [B*T, H]
                hist = F.one_hot(c, self.classes).sum(0).to(self.usage.dtype)
                self.usage.mul_(0.95).add_(hist)
        code = gumbel_softmax_st(logp, self.tau, hard, self.noise).flatten(-2)
        tcode = self.decoder.encode_template(self.norm(template))          # once per seq
        out, _ = self.decoder(code, tcode.repeat(3, 1), self.decoder.zero_state(code))
        # The decoder outputs the normalised displacement from the template: mesh =
        # template + out * expr_std + expr_mean. Squared error in mm per vertex.
        pred = (template.unsqueeze(1) + out.view(3, b, t, self.v, 3) * self.estd
                + self.emean)                                # [3, B, T, V, 3]
        d = (pred - meshes.unsqueeze(0)).square().sum(-1)    # [3, B, T, V]
        l_rec = d[0].mean()
        l_mouth = (d[1] * self.w_mouth).sum(-1).mean() / self.w_mouth.sum()
        l_upper = (d[2] * self.w_upper).sum(-1).mean() / self.w_upper.sum()
        l_eye = (d[2] * self.w_eyelid).sum(-1).mean() / self.w_eyelid.sum().clamp_min(1)
        sc = self.region_scale
        total = (self.tr.w_xmod * (sc[0] * l_mouth + sc[1] * l_upper)
                 + self.tr.w_eyelid * sc[2] * l_eye + self.tr.w_recon * l_rec)
        # Code usage (the diversity loss of wav2vec 2.0 for its Gumbel quantizer): per head,
        # 1 - perplexity / C of the batch-mean soft distribution of the reconstruction
        # branch. A code whose probability is ~0 everywhere gets no straight-through
        # gradient and never comes back; this term keeps the marginal spread out.
        pm = logp[:b].exp().mean((0, 1))                       # [H, C]
        ppl = torch.exp(-(pm * pm.clamp_min(1e-12).log()).sum(-1))
        l_use = (1.0 - ppl / self.classes).mean()
        if self.tr.w_usage > 0:
            total = total + self.tr.w_usage * l_use
        return total, torch.stack([l_rec, l_mouth, l_upper, l_eye, l_use]).detach()


STEP1_NAMES = ["rec", "mouth", "upper", "eyelid", "usage"]


class BaselineLoss(nn.Module):
    def __init__(self, model: RegressionBaseline, masks, cfg: Config):
        super().__init__()
        self.model = model
        self.register_buffer("w_mouth", region_weights(masks["mouth"], cfg.train.region_low))

    def forward(self, mel, ends, meshes, template, hard: bool = False):
        out = self.model.run_batch(mel, ends, template)
        l_rec = ((out - meshes) ** 2).sum(-1).mean()
        l_mouth = weighted_mse(out, meshes, self.w_mouth)
        return l_rec + l_mouth, torch.stack([l_rec, l_mouth]).detach()


class Step2Loss(nn.Module):
    """Teacher-forced cross-entropy of the context model. In training mode, `code_noise` of
    the input codes are replaced by uniformly drawn classes; the targets stay the true codes,
    so the model learns to predict from a history that is not always right, as when it
    samples its own."""

    def __init__(self, context, code_noise: float = 0.0):
        super().__init__()
        self.context = context
        self.code_noise = code_noise

    def forward(self, codes, audio, mask):
        inputs = codes
        if self.training and self.code_noise > 0:
            flip = torch.rand(codes.shape, device=codes.device) < self.code_noise
            inputs = torch.where(flip, torch.randint_like(codes, self.context.classes), codes)
        logits = self.context(inputs, audio)                   # [B, T, H, C]
        ce = F.cross_entropy(logits.flatten(0, 2), codes.flatten(), reduction="none")
        ce = ce.view(codes.shape)
        m = mask.unsqueeze(-1).expand_as(ce)
        loss = (ce * m).sum() / m.sum().clamp_min(1)
        return loss, loss.detach().unsqueeze(0)


# ---------------------------------------------------------------------------------------
# The generic loop
def param_groups(module: nn.Module, cfg: Config) -> List[Dict]:
    """Adam groups: the weights of layers with V*3 inputs get lr x train.lr_wide."""
    v3 = cfg.model.vertex_count * 3
    wide_ids = {id(m.weight) for m in module.modules()
                if isinstance(m, nn.Linear) and m.in_features == v3}
    wide = [p for p in module.parameters() if p.requires_grad and id(p) in wide_ids]
    rest = [p for p in module.parameters() if p.requires_grad and id(p) not in wide_ids]
    groups = [{"params": rest, "lr_scale": 1.0}]
    if wide:
        groups.append({"params": wide, "lr_scale": cfg.train.lr_wide})
    return groups


def lr_at(cfg: Config, it: int, iters: int) -> float:
    warm = min(1.0, (it + 1) / max(1, cfg.train.warmup))
    return warm * cfg.train.lr * (0.1 if it >= int(cfg.train.lr_drop_at * iters) else 1.0)


def run_loop(env: Env, stage: str, cfg: Config, out: Path, loss_mod: nn.Module,
             params: List[nn.Parameter], iters: int, next_batch, val_fn, names: List[str],
             save_extra, ck: Optional[Dict], progress: bool, sampler_rng) -> Dict:
    """Adam with lr x0.1 at lr_drop_at; resumes from ck; returns history."""
    wrapped = env.wrap(loss_mod)
    opt = torch.optim.Adam(params, lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    start, history = 0, []
    if ck is not None:
        opt.load_state_dict(ck["optim"])
        start, history = ck["iter"], ck.get("history", [])
        torch.set_rng_state(ck["rng"]["torch"][env.rank % len(ck["rng"]["torch"])])
        sampler_rng.bit_generator.state = ck["rng"]["numpy"][env.rank % len(ck["rng"]["numpy"])]
    log_path = out / f"{stage}.log.jsonl"
    bar = tqdm(range(start, iters), initial=start, total=iters, desc=stage,
               disable=not (progress and env.main), dynamic_ncols=True)
    t0 = time.time()
    running = None
    gnorm_run = None
    skipped = ck.get("skipped", 0) if ck is not None else 0   # over every run of this stage
    every_param = [p for g in opt.param_groups for p in g["params"]]   # params may be groups
    clip = cfg.train.baseline_grad_clip if stage == "baseline" else cfg.train.grad_clip
    clip = clip if clip > 0 else float("inf")

    def checkpoint(it: int, done: bool):
        torch_states = [torch.get_rng_state()]
        np_states = [sampler_rng.bit_generator.state]
        if env.world > 1:
            gathered = [None] * env.world
            dist.all_gather_object(gathered, (torch_states[0], np_states[0]))
            torch_states = [g[0] for g in gathered]
            np_states = [g[1] for g in gathered]
        if env.main:
            payload = {"kind": stage, "config": cfg.to_dict(), "iter": it, "done": done,
                       "optim": opt.state_dict(), "history": history, "skipped": skipped,
                       "rng": {"torch": torch_states, "numpy": np_states}}
            payload.update(save_extra())
            save_checkpoint(out / f"{stage}.ckpt", payload)
        env.barrier()

    for it in bar:
        for g in opt.param_groups:
            g["lr"] = lr_at(cfg, it, iters) * g.get("lr_scale", 1.0)
        if hasattr(loss_mod, "set_iter"):
            loss_mod.set_iter(it, iters)
        batch = next_batch()
        loss, parts = wrapped(*batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gnorm = float(torch.nn.utils.clip_grad_norm_(every_param, clip))
        if math.isfinite(gnorm):
            opt.step()
            # Running averages of good steps only: one inf would stay in them for good.
            vals = [float(loss)] + parts.tolist()
            running = vals if running is None else [0.9 * r + 0.1 * v
                                                    for r, v in zip(running, vals)]
            gnorm_run = gnorm if gnorm_run is None else 0.9 * gnorm_run + 0.1 * gnorm
        else:   # a non-finite gradient would make every weight NaN: this batch is skipped
            skipped += 1
            if running is None:
                running = [float("nan")] * (1 + len(names))
        post = {k: f"{v:.3g}" for k, v in zip(["loss"] + names, running)}
        post["gnorm"] = f"{gnorm_run or 0.0:.3g}"
        usage = loss_mod.usage_stats() if hasattr(loss_mod, "usage_stats") else None
        if usage is not None:
            post["ppl/head"] = "/".join(f"{x:.1f}" for x in usage["code_perplexity"])
        bar.set_postfix(post)
        last = it + 1 == iters
        if (it + 1) % cfg.train.val_every == 0 or last:
            val = env.mean(val_fn())
            rec = {"iter": it + 1, "train": running[0],
                   **{f"train_{k}": v for k, v in zip(names, running[1:])},
                   "val": val, "gnorm": gnorm_run, "skipped": skipped,
                   "seconds": time.time() - t0}
            if usage is not None:
                rec.update(usage)
            history.append(rec)
            if env.main:
                with open(log_path, "a") as f:
                    f.write(json.dumps(rec) + "\n")
                extra_txt = "" if usage is None else (
                    f" codes used/head {usage['codes_used']} perplexity/head "
                    f"{usage['code_perplexity']}")
                bar.write(f"{stage} iter {it + 1}: train {running[0]:.4g} val {val:.4g}"
                          + extra_txt)
        if (it + 1) % cfg.train.ckpt_every == 0 or last:
            checkpoint(it + 1, last)
    bar.close()
    if start >= iters and ck is not None:
        history = ck.get("history", [])
    return {"history": history, "seconds": time.time() - t0}


def _resume(out: Path, stage: str, cfg: Config, restart: bool) -> Optional[Dict]:
    path = out / f"{stage}.ckpt"
    if restart or not path.exists():
        return None
    return load_checkpoint(path, stage, cfg)


def data_description(ds: Dataset) -> Dict:
    return {"root": str(ds.root), "description": ds.info.get("description", ""),
            "seed": ds.info.get("seed"), "topology": ds.info.get("topology"),
            "splits": {k: len(v) for k, v in ds.info.get("splits", {}).items()},
            "identities": ds.info.get("identities")}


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
    ck = _resume(out, stage, cfg, restart)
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
    ck = _resume(out, "step2", cfg, restart)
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
    try:
        mp.spawn(this._spawned, args=(nproc, _free_port(), argv), nprocs=nproc, join=True)
    except mp.ProcessRaisedException as e:
        print(f"error: a rank failed: {e}", file=sys.stderr)
        return 1
    except mp.ProcessExitedException as e:
        print(f"error: a rank exited: {e}", file=sys.stderr)
        return 1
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
