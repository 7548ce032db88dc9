"""Evaluation of an exported model on a dataset split (paper §4; MESHTALK.md "Metrics").

  /usr/bin/python3 -m training.eval --model RUN/model.pt --data DATASET/test --json
      [--baseline RUN/baseline.pt] [--seeds 5] [--max-sequences N] [--facekit DIR]

Metrics, for each mode (audio-driven sampling, mean over --seeds seeds; argmax; reconstruction
= encode the true meshes with their audio and decode; the regression baseline):
  lip_error_mm          per frame the maximum L2 error over the lip vertices (masks.json
                        lip_vertices), averaged over all test frames
  vertex_error_mm       mean L2 error over all vertices and frames
  upper_face_std_ratio  per vertex, the std over time of the output (sqrt of the summed
                        per-coordinate variances, per sequence, averaged over sequences)
                        divided by the ground truth's; averaged over upper-face vertices
                        (upper_face mask > 0.5, ground-truth std > 1e-3 mm)
  blink_rate_ratio      blinks of the output / blinks of the ground truth over the split
perplexity: exp(mean NLL) of the context model on the test codes (argmax step-1 encodings),
per code, i.e. p(c|a)^(-1/(T*H)).

Blink detection: eyelid aperture a(t) = mean of |p37-p41|, |p38-p40|, |p43-p47|, |p44-p46|
over the Multi-PIE 68 landmarks of the face model (manifest.json landmarks68); r(t) = a(t) /
a(template). A blink starts when r drops below 0.5 and the next one cannot start before r
has risen above 0.7 again (hysteresis).
The top-level keys are the audio-driven sampling mode's values.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Dict, List, Optional

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from .config import Config
from .data import Dataset, DatasetError
from .export import load_exported
from .facemodel import FaceModel
from .model import gumbel_noise
from .env import set_threads

EYE_PAIRS = [(37, 41), (38, 40), (43, 47), (44, 46)]


def aperture(meshes: torch.Tensor, landmarks: List[int]) -> torch.Tensor:
    """meshes [..., V, 3] -> mean eyelid aperture [...] (mm)."""
    d = [(meshes[..., landmarks[a], :] - meshes[..., landmarks[b], :]).norm(dim=-1)
         for a, b in EYE_PAIRS]
    return torch.stack(d, -1).mean(-1)


def count_blinks(ratio: np.ndarray, close: float = 0.5, reopen: float = 0.7) -> int:
    n, armed = 0, True
    for r in ratio:
        if armed and r < close:
            n += 1
            armed = False
        elif not armed and r > reopen:
            armed = True
    return n


class Accumulator:
    def __init__(self, v: int, upper: torch.Tensor, lips: torch.Tensor, landmarks):
        self.lip, self.vert, self.frames, self.blinks = 0.0, 0.0, 0, 0
        self.sd_sum = torch.zeros(v, dtype=torch.float64)
        self.nseq = 0
        self.upper, self.lips, self.landmarks = upper, lips, landmarks

    def add(self, pred: torch.Tensor, gt: torch.Tensor, template: torch.Tensor):
        err = (pred - gt).norm(dim=-1)                          # [T, V]
        self.lip += float(err[:, self.lips].max(-1).values.sum())
        self.vert += float(err.mean(-1).sum())
        self.frames += err.shape[0]
        self.sd_sum += pred.double().var(0, unbiased=False).sum(-1).sqrt()
        self.nseq += 1
        ratio = (aperture(pred, self.landmarks) / aperture(template, self.landmarks)).numpy()
        self.blinks += count_blinks(ratio)

    def result(self, truth: "Accumulator") -> Dict:
        sd_out = self.sd_sum / max(self.nseq, 1)
        sd_gt = truth.sd_sum / max(truth.nseq, 1)
        sel = self.upper & (sd_gt > 1e-3)
        std_ratio = float((sd_out[sel] / sd_gt[sel]).mean()) if bool(sel.any()) else None
        return {"lip_error_mm": self.lip / max(self.frames, 1),
                "vertex_error_mm": self.vert / max(self.frames, 1),
                "upper_face_std_ratio": std_ratio,
                "blink_rate_ratio": (self.blinks / truth.blinks) if truth.blinks else None,
                "blinks": self.blinks}


def _mean_dicts(ds: List[Dict]) -> Dict:
    out = {}
    for k in ds[0]:
        vals = [d[k] for d in ds if d[k] is not None]
        out[k] = float(np.mean(vals)) if vals else None
    return out


@torch.no_grad()
def evaluate(model_path: str, data: str, baseline: Optional[str] = None, seeds: int = 5,
             max_sequences: Optional[int] = None, facekit: Optional[str] = None,
             progress: bool = True) -> Dict:
    model, meta = load_exported(model_path)
    if meta.get("model") != "meshtalk":
        raise ValueError(f"{model_path}: not a MeshTalk model ({meta.get('model')})")
    cfg = Config.from_dict(meta["config"])
    face = FaceModel(facekit, cfg.model.vertex_count)
    if face.fingerprint["triangles_sha256"] != meta["topology"]["triangles_sha256"]:
        raise ValueError(f"{model_path}: topology fingerprint differs from the face model "
                         f"{face.path}")
    ds = Dataset(data, None, cfg, face, progress=progress)
    base = None
    if baseline:
        base, bmeta = load_exported(baseline)
        if bmeta.get("vertex_count") != cfg.model.vertex_count:
            raise ValueError(f"{baseline}: vertex_count {bmeta.get('vertex_count')} != "
                             f"{cfg.model.vertex_count}")
    v, h, c = cfg.model.vertex_count, cfg.model.heads, cfg.model.classes
    upper = ds.masks["upper_face"] > 0.5
    lips = ds.masks["lip_vertices"]
    mk = lambda: Accumulator(v, upper, lips, face.landmarks)   # noqa: E731
    truth, argmax, recon, reg = mk(), mk(), mk(), mk()
    samp = [mk() for _ in range(seeds)]
    nll, ncodes = 0.0, 0
    n = len(ds) if max_sequences is None else min(len(ds), max_sequences)
    for i in tqdm(range(n), desc="eval", disable=not progress):
        s = ds.sequences[i]
        gt, tm = ds.meshes(i), ds.template(i)
        truth.add(gt, gt, tm)
        a = model.audio_codes(s.mel, s.frames)
        codes = model.encode(gt, a, tm)
        logits = model.context_logits(codes, a)
        nll += float(F.cross_entropy(logits.reshape(-1, c), codes.reshape(-1), reduction="sum"))
        ncodes += codes.numel()
        recon.add(model.decode(codes, tm), gt, tm)
        argmax.add(model.decode(model.sample(a, torch.zeros(s.frames, h, c)), tm), gt, tm)
        for k in range(seeds):
            g = gumbel_noise((s.frames, h, c), 1000003 * (k + 1) + i)
            samp[k].add(model.decode(model.sample(a, g), tm), gt, tm)
        if base is not None:
            reg.add(base.animate(s.mel, tm, s.frames), gt, tm)
    per_seed = [acc.result(truth) for acc in samp]
    modes = {"sampling": dict(_mean_dicts(per_seed), seeds=per_seed),
             "argmax": argmax.result(truth), "reconstruction": recon.result(truth)}
    if base is not None:
        modes["regression_baseline"] = reg.result(truth)
    top = modes["sampling"]
    return {"lip_error_mm": top["lip_error_mm"], "vertex_error_mm": top["vertex_error_mm"],
            "upper_face_std_ratio": top["upper_face_std_ratio"],
            "blink_rate_ratio": top["blink_rate_ratio"],
            "perplexity": math.exp(nll / max(ncodes, 1)),
            "modes": modes, "sequences": n, "frames": truth.frames,
            "truth_blinks": truth.blinks, "model": str(model_path),
            "quantized": meta.get("quantized"), "engine": meta.get("engine")}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.eval", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True, help="exported MeshTalk .pt")
    p.add_argument("--data", required=True, help="DATASET/test (a split folder)")
    p.add_argument("--baseline", default=None, help="exported regression baseline .pt")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--max-sequences", type=int, default=None)
    p.add_argument("--facekit", default=None)
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--threads", type=int, default=0)
    args = p.parse_args(argv)
    if args.threads:
        set_threads(args.threads)
    try:
        res = evaluate(args.model, args.data, args.baseline, args.seeds, args.max_sequences,
                       args.facekit, progress=not args.json)
    except (DatasetError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        for mode, r in res["modes"].items():
            print(f"{mode:20s} lip {r['lip_error_mm']:.3f} mm  vertex {r['vertex_error_mm']:.3f} mm"
                  f"  upper std ratio {r['upper_face_std_ratio']}  blink ratio "
                  f"{r['blink_rate_ratio']}")
        print(f"perplexity {res['perplexity']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
