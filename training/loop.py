"""The training loop every stage runs: Adam with warm-up and one learning-rate drop,
gradient clipping that skips non-finite steps, validation, the log, checkpoints and resuming
(training/README.md)."""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Dict, List, Optional

import torch
import torch.distributed as dist
from torch import nn
from tqdm import tqdm

from .checkpoint import load_checkpoint, save_checkpoint
from .config import Config
from .data import Dataset
from .env import Env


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


def resume_checkpoint(out: Path, stage: str, cfg: Config, restart: bool) -> Optional[Dict]:
    path = out / f"{stage}.ckpt"
    if restart or not path.exists():
        return None
    return load_checkpoint(path, stage, cfg)


def data_description(ds: Dataset) -> Dict:
    return {"root": str(ds.root), "description": ds.info.get("description", ""),
            "seed": ds.info.get("seed"), "topology": ds.info.get("topology"),
            "splits": {k: len(v) for k, v in ds.info.get("splits", {}).items()},
            "identities": ds.info.get("identities")}
