"""Export -> reload gives the same outputs; int8 within a stated bound of float; streaming
methods of the exported file equal its whole-sequence path; meta.json as DESIGN.md says."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from training.config import tiny
from training.data import Dataset
from training.export import load_exported, load_trained
from training.facemodel import topology_fingerprint, triangulate, read_obj
from training.model import gumbel_noise

REPO = Path(__file__).resolve().parents[2]

# Stated int8-vs-float bound (dynamic qint8, onednn): decoding the same codes, the mean
# per-vertex distance stays below 0.25 mm and the maximum below 2 mm; audio codes within 5%
# of their range.
INT8_MEAN_MM, INT8_MAX_MM, INT8_AUDIO_REL = 0.25, 2.0, 0.05


@pytest.fixture(scope="module")
def seq(dataset_dir, face):
    ds = Dataset(dataset_dir, "test", tiny(), face)
    s = ds.sequences[0]
    return s.mel, s.frames, ds.template(0), ds.meshes(0)


def test_reload_gives_the_same_outputs(exported, trained_run, seq):
    mel, frames, tmpl, gt = seq
    _, cfg, eager, _ = load_trained(trained_run / "step2.ckpt")
    sut, meta = load_exported(exported["float"])
    h, c = cfg.model.heads, cfg.model.classes
    g = gumbel_noise((frames, h, c), 11)
    with torch.no_grad():
        a_e, a_s = eager.audio_codes(mel, frames), sut.audio_codes(mel, frames)
        assert float((a_e - a_s).abs().max()) < 1e-5
        assert torch.equal(eager.encode(gt, a_e, tmpl), sut.encode(gt, a_s, tmpl))
        assert float((eager.animate(mel, tmpl, g) - sut.animate(mel, tmpl, g)).abs().max()) < 1e-3
    _, bcfg, beager, _ = load_trained(trained_run / "baseline.ckpt")
    bsut, bmeta = load_exported(exported["baseline"])
    with torch.no_grad():
        d = (beager.animate(mel, tmpl, frames) - bsut.animate(mel, tmpl, frames)).abs().max()
    assert float(d) < 1e-3 and bmeta["model"] == "regression_baseline"


def test_int8_agrees_with_float_within_bound(exported, seq):
    mel, frames, tmpl, gt = seq
    f, _ = load_exported(exported["float"])
    q, qmeta = load_exported(exported["int8"])
    assert qmeta["quantized"] and qmeta["engine"] in torch.backends.quantized.supported_engines
    # Every part's Linear and LSTM layers are int8, the audio encoder's too.
    assert quantized_parts(q) == {"audio", "expr", "fusion", "decoder", "context"}
    assert qmeta["quantization"]["float_parts"] == []
    with torch.no_grad():
        af, aq = f.audio_codes(mel, frames), q.audio_codes(mel, frames)
        rel = float((af - aq).abs().max() / (af.max() - af.min()).clamp_min(1e-6))
        codes = f.encode(gt, af, tmpl)
        dist = (f.decode(codes, tmpl) - q.decode(codes, tmpl)).norm(dim=-1)
    print(f"int8 vs float: audio rel {rel:.4f}, decode mean {float(dist.mean()):.4f} mm, "
          f"max {float(dist.max()):.4f} mm")
    assert rel < INT8_AUDIO_REL
    assert float(dist.mean()) < INT8_MEAN_MM and float(dist.max()) < INT8_MAX_MM


def quantized_parts(module):
    """The top-level parts of a scripted module holding a dynamically quantized layer."""
    return {n.split(".")[0] for n, m in module.named_modules()
            if n and "quantized" in m._c._type().qualified_name()}


def test_int8_float_parts_stay_float_and_are_recorded(trained_run, tmp_path):
    from training.export import export
    out = tmp_path / "model_int8_audio_float.pt"
    meta = export(trained_run / "step2.ckpt", out, int8=True, float_parts=["audio"])
    sut, _ = load_exported(out)
    assert quantized_parts(sut) == {"expr", "fusion", "decoder", "context"}
    assert meta["quantization"]["float_parts"] == ["audio"]
    with pytest.raises(ValueError, match="no such part.*audio, expr"):
        export(trained_run / "step2.ckpt", tmp_path / "x.pt", int8=True, float_parts=["ears"])


@pytest.mark.parametrize("which", ["float", "int8"])
def test_exported_streaming_equals_whole_sequence(exported, seq, which):
    """Float: streaming equals the whole-sequence path (1e-5 on codes). int8: dynamic
    quantization picks the activation scale per call (one mel frame vs the whole window), so
    the two paths agree only within the int8 bound, not bit for bit."""
    mel, frames, tmpl, _ = seq
    audio_tol = 1e-5 if which == "float" else None
    mesh_tol = 1e-3 if which == "float" else INT8_MAX_MM
    sut, meta = load_exported(exported[which])
    h, c = meta["heads"], meta["classes"]
    la, ctx = meta["audio"]["lookahead_frames"], meta["audio"]["context_frames"]
    frames = min(frames, 40)
    with torch.no_grad():
        whole = sut.audio_codes(mel, frames)
        # Visual frame t's code comes from the push of mel frame j(t) + lookahead.
        pushes = [(2 * 16000 * t + 160 * 30) // (2 * 160 * 30) + la for t in range(frames)]
        state = sut.audio_initial_state()
        assert list(state.shape) == meta["state"]["audio"]
        got = {}
        for j in range(pushes[-1] + 1):
            frame = mel[j] if j < mel.shape[0] else torch.full((80,), -13.815510749816895)
            code, state = sut.audio_push(frame, state)
            got[j] = code
        streamed = torch.stack([got[j] for j in pushes])
        diff = float((streamed - whole).abs().max())
        if audio_tol is not None:
            assert diff < audio_tol
        else:
            assert diff / float(whole.max() - whole.min()) < INT8_AUDIO_REL
        g = gumbel_noise((frames, h, c), 5)
        codes = sut.sample(streamed, g)
        cstate = sut.context_initial_state()
        dstate = sut.decoder_initial_state()
        tcode = sut.encode_template(tmpl)
        meshes = sut.decode(codes, tmpl)
        for t in range(frames):
            ct, _, cstate = sut.context_step(streamed[t], g[t], cstate)
            assert torch.equal(ct, codes[t])
            mesh, dstate = sut.decode_step(ct, tcode, dstate)
            assert float((mesh - meshes[t]).norm(dim=-1).max()) < mesh_tol


def test_meta_json_has_the_design_keys(exported, face):
    _, meta = load_exported(exported["float"])
    for key in ("format_version", "sample_rate", "fps", "mel", "lookahead_ms", "heads",
                "classes", "vertex_count", "topology", "normalisation", "masks",
                "lip_vertices", "quantized", "engine", "data", "methods", "state"):
        assert key in meta, key
    assert meta["sample_rate"] == 16000 and meta["fps"] == 30 and meta["lookahead_ms"] == 100
    assert meta["vertex_count"] == 6706
    # The fingerprint is recomputable from neutral.obj alone (what the C++ side does).
    _, polys = read_obj(face.path / "neutral.obj")
    fp = topology_fingerprint(triangulate(polys, 6706), 6706)
    assert {k: meta["topology"][k] for k in fp} == fp
    assert fp["triangle_count"] == 13120
    assert len(meta["masks"]["mouth"]) == 6706 and meta["lip_vertices"]
    assert meta["quantized"] is False and meta["engine"] is None


def test_loading_a_non_model_is_a_clear_error(tmp_path):
    bad = tmp_path / "model.pt"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match=str(bad)):
        load_exported(bad)


def test_eval_json_keys(exported, dataset_dir):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run([sys.executable, "-m", "training.eval", "--model", str(exported["float"]),
                        "--data", str(dataset_dir / "test"), "--baseline",
                        str(exported["baseline"]), "--seeds", "2", "--json", "--threads", "2"],
                       cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout)
    for key in ("lip_error_mm", "vertex_error_mm", "upper_face_std_ratio", "blink_rate_ratio",
                "perplexity"):
        assert key in res
    assert set(res["modes"]) == {"sampling", "argmax", "reconstruction", "regression_baseline"}
    assert len(res["modes"]["sampling"]["seeds"]) == 2
    assert res["lip_error_mm"] >= 0 and res["perplexity"] >= 1.0
    assert res["truth_blinks"] > 0


def test_recipe_runs_every_stage_on_a_given_dataset(dataset_dir, tmp_path):
    from training.tests.conftest import FAST
    out = tmp_path / "recipe"
    # As if an earlier run had spent 1000 s in step 1 before being interrupted: the times of
    # the runs that resume a recipe add up.
    out.mkdir()
    (out / "recipe.json").write_text(json.dumps({"config": "tiny", "seconds": {"step1": 1000.0}}))
    cmd = [sys.executable, "-m", "training.recipe", "--config", "tiny", "--data",
           str(dataset_dir), "--out", str(out), "--no-progress", "--eval-sequences", "1"]
    for s in FAST:
        cmd += ["--set", s.replace("12", "4").replace("=6", "=2")]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    for f in ("step1.ckpt", "step2.ckpt", "baseline.ckpt", "model.pt", "model_int8.pt",
              "baseline.pt", "eval.json", "recipe.json"):
        assert (out / f).is_file(), f
    res = json.loads((out / "eval.json").read_text())
    assert "lip_error_mm" in res and res["sequences"] == 1
    # FAST's train.threads=2: the baseline trained beside steps 1 and 2, one thread each.
    assert "baseline: " in (out / "baseline.out").read_text()
    times = json.loads((out / "recipe.json").read_text())["seconds"]
    assert times["step1"] > 1000.0 and times["step2"] > 0 and times["eval"] > 0
