"""Export a trained model to TorchScript (float, and int8 with dynamic quantization) with the
meta.json extra file of DESIGN.md "Model file".

  /usr/bin/python3 -m training.export --ckpt RUN/step2.ckpt --out RUN/model.pt
  /usr/bin/python3 -m training.export --ckpt RUN/step2.ckpt --out RUN/model_int8.pt --int8
  /usr/bin/python3 -m training.export --ckpt RUN/baseline.ckpt --out RUN/baseline.pt

int8: torch.quantization.quantize_dynamic(qint8) of every nn.Linear and nn.LSTM (the context
model's code embedding stays float; float files carry the pack_step() weights, int8 files do
not). `--float-parts audio` leaves the named top-level parts float; meta.json records them.
Packed for the quantized engine recorded in
meta.json ("engine"): onednn where available (Debian's libtorch has no fbgemm), else
qnnpack. The per-vertex normalisation lives in the model as buffers `vertex_mean` and
`vertex_std` ([V, 3], mm); no template or triangle list is stored.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Dict, Optional, Sequence

import torch
from torch import nn

from . import FORMAT_VERSION
from .config import Config
from .data import DatasetError, load_masks, split_root
from .model import MeshTalk, RegressionBaseline
from .checkpoint import CheckpointError, load_checkpoint, load_state

ENGINE_PREFERENCE = ["onednn", "qnnpack", "x86", "fbgemm"]

TRIANGULATION = ("neutral.obj f lines in file order, 1-based -> 0-based; polygon "
                 "(v0..vn-1) split as a fan (v0, vi, vi+1), i = 1..n-2; polygons with any "
                 "vertex >= vertex_count dropped; sha256 over the F x 3 uint32 little-endian "
                 "index array, row-major")


def choose_engine() -> str:
    engines = torch.backends.quantized.supported_engines
    for e in ENGINE_PREFERENCE:
        if e in engines:
            return e
    raise RuntimeError(f"no quantized engine among {engines}")


def method_table(kind: str, cfg: Config, model) -> Dict[str, str]:
    m = cfg.model
    v, h, c, a, n = m.vertex_count, m.heads, m.classes, m.audio_code, cfg.mel.n_mels
    common = {
        "audio_initial_state": f"() -> state[{model.audio.state_size}]",
        "audio_push": f"(mel_frame[{n}], state[{model.audio.state_size}]) -> "
                      f"(audio_code[{a}], state)",
        "encode_template": f"(template[{v},3] mm) -> template_code[{sum(model.decoder.sizes)}]",
        "decoder_initial_state": f"() -> state[2,{m.dec_lstm_layers},{m.dec_hidden[-1]}]",
    }
    if kind == "baseline":
        common.update({
            "decode_step": f"(audio_code[{a}], template_code, state) -> (mesh[{v},3], state)",
            "animate": f"(mel[M,{n}], template[{v},3], frames:int) -> meshes[frames,{v},3]",
            "forward": "same as animate"})
        return common
    common.update({
        "context_initial_state": f"() -> state[{model.context.state_size}] (zeros)",
        "context_step": f"(audio_code[{a}], gumbel[{h},{c}] (zeros: argmax), state) -> "
                        f"(codes[{h}] int64, logits[{h},{c}], state)",
        "context_bases": f"(audio_code[{a}], state) -> (bases[{len(m.ctx_dilations)},{h},"
                         f"{m.ctx_hidden}], oa[{h},{c}]) (the codes-independent part of "
                         f"context_step; the rest runs on the attributes step_cur_w, "
                         f"step_cur_b, step_out_w, step_out_b and context.emb.weight)",
        "decode_step": f"(codes[{h}] int64, template_code, state) -> (mesh[{v},3] mm, state)",
        "audio_codes": f"(mel[M,{n}], frames:int) -> audio_codes[frames,{a}]",
        "audio_window_code": f"(window[{model.audio.window},{n}]) -> audio_code[{a}] (reference "
                             f"path, from scratch)",
        "sample": f"(audio_codes[T,{a}], gumbel[T,{h},{c}]) -> codes[T,{h}]",
        "context_logits": f"(codes[T,{h}], audio_codes[T,{a}]) -> logits[T,{h},{c}]",
        "encode": f"(meshes[T,{v},3], audio_codes[T,{a}], template[{v},3]) -> codes[T,{h}]",
        "decode": f"(codes[T,{h}], template[{v},3]) -> meshes[T,{v},3]",
        "animate": f"(mel[M,{n}], template[{v},3], gumbel[T,{h},{c}]) -> meshes[T,{v},3]",
        "forward": "same as animate"})
    return common


def build_meta(kind: str, ck: Dict, cfg: Config, model, masks: Dict, quantized: bool,
               engine: Optional[str]) -> Dict:
    m = cfg.model
    hop_ms = 1000 * cfg.mel.hop // cfg.mel.sample_rate
    la = m.lookahead_ms // hop_ms
    ctx = m.context_ms // hop_ms
    fp = dict(ck["fingerprint"])
    fp["triangulation"] = TRIANGULATION
    meta = {
        "format_version": FORMAT_VERSION,
        "model": "meshtalk" if kind != "baseline" else "regression_baseline",
        "sample_rate": cfg.mel.sample_rate,
        "fps": m.fps,
        "mel": cfg.mel.to_meta(),
        "lookahead_ms": m.lookahead_ms,
        "context_ms": m.context_ms,
        "audio": {
            "code_size": m.audio_code, "lookahead_frames": la, "context_frames": ctx,
            "window_frames": ctx + la + 1, "receptive_frames": model.audio.receptive,
            "visual_to_mel": "j(t) = floor((2*sample_rate*t + hop*fps) / (2*hop*fps)) = "
                             "round(t*100/30)",
            "code_of_frame": "visual frame t's audio code is the output of audio_push for "
                             "mel frame j(t) + lookahead_frames; mel frames before 0 and "
                             "after the end are silence, ln(log_offset)",
        },
        "heads": m.heads,
        "classes": m.classes,
        "vertex_count": m.vertex_count,
        "topology": fp,
        "normalisation": {"storage": "buffers", "mean": "vertex_mean", "std": "vertex_std",
                          "shape": [m.vertex_count, 3], "units": "mm",
                          "formula": "x_norm = (x - vertex_mean) / vertex_std",
                          **({"expression_input": {
                              "mean": "expr_mean", "std": "expr_std",
                              "formula": "e_norm = (x - template - expr_mean) / expr_std"}}
                             if hasattr(model, "expr_mean") else {})},
        "masks": {k: [round(float(x), 4) for x in masks[k].tolist()]
                  for k in ("mouth", "eyelids", "upper_face")},
        "lip_vertices": [int(i) for i in masks["lip_vertices"].tolist()],
        "quantized": quantized,
        "quantization": ({"scheme": "dynamic", "dtype": "qint8", "modules": ["Linear", "LSTM"]}
                         if quantized else None),
        "engine": engine,
        "state": {
            "audio": [model.audio.state_size],
            "context": [model.context.state_size] if kind != "baseline" else None,
            "decoder": [2, m.dec_lstm_layers, m.dec_hidden[-1]],
            "template_code": [sum(model.decoder.sizes)],
        },
        "methods": method_table(kind, cfg, model),
        "sampling": "Gumbel-max per head: code = argmax(logits + g), g = -ln(-ln(U)), "
                    "U ~ uniform(0,1); g = 0 gives argmax",
        "data": ck.get("data", {}),
        "training": {"config": cfg.name, "iterations": ck.get("iter"),
                     "torch": torch.__version__,
                     "final_val": (ck.get("history") or [{}])[-1].get("val")},
        "config": cfg.to_dict(),
    }
    return meta


def load_trained(ckpt_path) -> tuple:
    """(kind, cfg, eager model, checkpoint) from a step2 or baseline checkpoint."""
    ck = load_checkpoint(ckpt_path)
    kind = ck.get("kind")
    if kind not in ("step2", "baseline", "step1"):
        raise CheckpointError(f"{ckpt_path}: cannot export a '{kind}' checkpoint")
    cfg = Config.from_dict(ck["config"])
    model = RegressionBaseline(cfg) if kind == "baseline" else MeshTalk(cfg)
    load_state(model, ck["model"], ckpt_path)
    model.eval()
    return kind, cfg, model, ck


def export(ckpt_path, out_path, int8: bool = False, data: Optional[str] = None,
           float_parts: Sequence[str] = ()) -> Dict:
    kind, cfg, model, ck = load_trained(ckpt_path)
    data_root = data or ck.get("data", {}).get("root")
    if not data_root:
        raise DatasetError(f"{ckpt_path}: no dataset recorded; pass --data")
    root, _ = split_root(data_root)
    masks = load_masks(root, cfg.model.vertex_count)
    engine = None
    if kind != "baseline" and not int8:
        # Stacked per-head weights for context_step (float files; an int8 file's runtime reads
        # its quantized per-head Linears, and the float copies would be 16 MB of its 57).
        model.context.pack_step()
    if int8:
        engine = choose_engine()
        torch.backends.quantized.engine = engine
        parts = [n for n, _ in model.named_children()]
        unknown = [p for p in float_parts if p not in parts]
        if unknown:
            raise ValueError(f"--float-parts {','.join(unknown)}: the {kind} model has no such "
                             f"part (its parts: {', '.join(parts)})")
        # Every Linear and LSTM of the parts quantized; the code embedding stays float.
        spec = {n: torch.quantization.default_dynamic_qconfig for n in parts
                if n not in float_parts}
        spec[nn.Embedding] = None
        model = torch.quantization.quantize_dynamic(model, spec, dtype=torch.qint8)
    meta = build_meta(kind, ck, cfg, model, masks, int8, engine)
    if int8:
        meta["quantization"]["float_parts"] = sorted(float_parts)
    scripted = torch.jit.script(model)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    scripted.save(str(out_path), _extra_files={"meta.json": json.dumps(meta)})
    return meta


def load_exported(path):
    """(scripted module, meta dict); ValueError naming the file if it is not one of ours."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: model file missing")
    files = {"meta.json": ""}
    try:
        mod = torch.jit.load(str(path), _extra_files=files, map_location="cpu")
    except Exception as e:
        raise ValueError(f"{path}: not a TorchScript model ({str(e)[:200]})") from e
    try:
        meta = json.loads(files["meta.json"])
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: meta.json missing or not JSON") from e
    if meta.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"{path}: meta format_version {meta.get('format_version')!r}, "
                         f"expected {FORMAT_VERSION}")
    if meta.get("engine"):
        torch.backends.quantized.engine = meta["engine"]
    return mod, meta


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m training.export", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", required=True, help="RUN/step2.ckpt or RUN/baseline.ckpt")
    p.add_argument("--out", required=True, help="output .pt file")
    p.add_argument("--int8", action="store_true", help="dynamic int8 quantization of every "
                   "Linear and LSTM")
    p.add_argument("--float-parts", default="", metavar="PART[,PART]",
                   help="with --int8: top-level parts left float, e.g. 'audio' (the audio "
                   "encoder, faster in float)")
    p.add_argument("--data", default=None, help="dataset (for masks.json); default: the "
                   "one recorded in the checkpoint")
    args = p.parse_args(argv)
    try:
        float_parts = [x for x in args.float_parts.split(",") if x]
        if float_parts and not args.int8:
            raise ValueError("--float-parts needs --int8")
        meta = export(args.ckpt, args.out, args.int8, args.data, float_parts)
    except (CheckpointError, DatasetError, ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{args.out}: {meta['model']} V={meta['vertex_count']} H={meta['heads']} "
          f"C={meta['classes']} quantized={meta['quantized']} engine={meta['engine']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
