"""Writes tiny datasets in the exact on-disk format of docs/dataset-format.md, for tests,
until (and independently of) the C++ generator `meshtalk-lab dataset`.

Sequences are plausible and learnable: random identity coefficients; a speech-like loudness
envelope (random syllable bumps) that modulates a few sines (the audio) and drives jawOpen
and a little mouthFunnel (so audio -> mouth is learnable); blinks as random pulses on
eyeBlink_L/R and smooth random brows, independent of the audio (the one-to-many part).
Masks are derived from the blendshapes as the generator does.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from training.facemodel import FaceModel
from training.mel import write_wav

SR, FPS = 16000, 30


def _smooth(rng, n, scale, cutoff_frames):
    x = rng.standard_normal(n + 4 * cutoff_frames)
    k = np.hanning(2 * cutoff_frames + 1)
    k /= k.sum()
    return np.convolve(x, k, mode="same")[2 * cutoff_frames: 2 * cutoff_frames + n] * scale


def make_sequence(rng, names, seconds):
    n = int(seconds * SR)
    frames = FPS * n // SR
    t = np.arange(n) / SR
    # Syllable envelope: bumps 120-250 ms long, gaps between.
    env = np.zeros(n)
    pos = rng.uniform(0.05, 0.3)
    while pos < seconds - 0.2:
        dur = rng.uniform(0.12, 0.25)
        amp = rng.uniform(0.4, 1.0)
        a, b = int(pos * SR), int(min(pos + dur, seconds) * SR)
        env[a:b] += amp * np.sin(np.linspace(0, np.pi, b - a)) ** 2
        pos += dur + rng.uniform(0.03, 0.25)
    f0 = rng.uniform(100, 220)
    carrier = sum(rng.uniform(0.3, 1.0) * np.sin(2 * np.pi * f0 * h * t + rng.uniform(0, 6))
                  for h in (1, 2, 3, 5))
    audio = 0.25 * env * carrier / 3.0 + 1e-4 * rng.standard_normal(n)
    # Visual weights at frame times t / 30 s.
    ft = (np.arange(frames) * SR) // FPS
    w = np.zeros((frames, len(names)), dtype=np.float32)
    e = env[np.minimum(ft, n - 1)]
    w[:, names.index("jawOpen")] = 0.55 * e
    w[:, names.index("mouthFunnel")] = 0.2 * e
    for side in ("L", "R"):
        w[:, names.index(f"browInnerUp_{side}")] = np.clip(_smooth(rng, frames, 3.0, 15), 0, 1)
    blink = np.zeros(frames)
    f = int(rng.uniform(5, 40))
    while f < frames:
        d = int(rng.integers(3, 7))
        blink[f:f + d] = np.sin(np.linspace(0, np.pi, d + 2)[1:-1])[: max(0, min(d, frames - f))]
        f += d + int(rng.uniform(40, 110))
    w[:, names.index("eyeBlink_L")] = blink
    w[:, names.index("eyeBlink_R")] = blink
    return audio.astype(np.float32), np.clip(w, 0, 1).astype(np.float32), frames


def masks_from_face(face: FaceModel):
    names = face.expression_names
    E = face.expressions.view(len(names), -1, 3).norm(dim=-1).numpy()   # [53, V]

    def region(prefixes):
        rows = [i for i, n in enumerate(names) if n.startswith(prefixes)]
        m = E[rows].max(0)
        return np.clip(m / max(np.percentile(m, 99), 1e-6), 0, 1)

    mouth = region(("jaw", "mouth", "cheek"))
    eyelids = (region(("eyeBlink",)) > 0.2).astype(np.float32)
    upper = region(("brow", "eye"))
    lips = list(range(48, 68))
    return {"vertex_count": face.vertex_count, "mouth": np.round(mouth, 4).tolist(),
            "eyelids": eyelids.tolist(), "upper_face": np.round(upper, 4).tolist(),
            "lip_vertices": [face.landmarks[i] for i in lips]}


def write_dataset(out, seed=1, counts=(4, 1, 1), sentences=2, seconds=(2.5, 4.0),
                  face: FaceModel = None, vertex_count=6706):
    out = Path(out)
    face = face or FaceModel(None, vertex_count)
    rng = np.random.default_rng(seed)
    names = face.expression_names
    splits, ident = {}, 0
    for split, n_id in zip(("train", "val", "test"), counts):
        splits[split] = []
        for _ in range(n_id):
            coeffs = rng.standard_normal(100).astype(np.float32)
            for _ in range(sentences):
                name = f"seq_{sum(len(v) for v in splits.values()):06d}"
                d = out / split / name
                d.mkdir(parents=True, exist_ok=True)
                audio, w, frames = make_sequence(rng, names, rng.uniform(*seconds))
                write_wav(d / "audio.wav", audio, SR)
                w.astype("<f4").tofile(d / "weights.f32")
                meta = {"split": split, "identity_id": ident, "identity": coeffs.tolist(),
                        "voice": {"name": "sines", "language": "none", "variant": "",
                                  "pitch": 0, "rate_wpm": 0},
                        "text": "", "phonemes": [], "frames": frames,
                        "seed": int(rng.integers(0, 2**31))}
                (d / "meta.json").write_text(json.dumps(meta))
                splits[split].append(name)
            ident += 1
    info = {"format_version": 1, "seed": seed, "sample_rate": SR, "fps": FPS,
            "topology": "narrow" if face.vertex_count == 6706 else "full",
            "vertex_count": face.vertex_count,
            "triangle_count": face.fingerprint["triangle_count"],
            "expression_names": names, "identity_modes": 100, "splits": splits,
            "identities": {k: c for k, c in zip(("train", "val", "test"), counts)},
            "description": "pytest fixture: sines with syllable envelopes driving jawOpen"}
    (out / "dataset.json").write_text(json.dumps(info, indent=1))
    (out / "masks.json").write_text(json.dumps(masks_from_face(face)))
    return out


if __name__ == "__main__":
    import sys
    write_dataset(sys.argv[1], counts=(8, 2, 2), sentences=3)
