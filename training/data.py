"""Dataset reader for docs/dataset-format.md (format version 1), with validation that names
the offending file, an in-memory cache (log-mel and weights per sequence, one identity face
per person), and batch composition of meshes from the face model on the fly.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np
import torch

from . import DATASET_FORMAT_VERSION
from .config import Config, MelConfig
from .augment import (POSTROLL, active_power, apply_plan, check_config, draw_plan,
                      speed_resample)
from .facemodel import FaceModel
from .mel import augment_log_mel, log_mel, read_wav, silence_value, visual_to_mel


class DatasetError(ValueError):
    """A dataset file is missing, corrupt or does not match the model/face model."""


def _load_json(path: Path):
    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    try:
        with open(path) as f:
            return json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from e


def split_root(path) -> Tuple[Path, Optional[str]]:
    """DIR (with dataset.json) -> (DIR, None); DIR/test -> (DIR, 'test')."""
    p = Path(path)
    if (p / "dataset.json").is_file():
        return p, None
    if (p.parent / "dataset.json").is_file():
        return p.parent, p.name
    raise DatasetError(f"{p / 'dataset.json'}: missing (neither {p} nor its parent is a dataset)")


@dataclass
class Sequence:
    name: str
    path: Path
    identity_id: int
    identity: np.ndarray      # [100] identity coefficients
    weights: torch.Tensor     # [T, 53]
    mel: torch.Tensor         # [M, n_mels]
    frames: int
    audio: Optional[np.ndarray] = None   # [N] int16 samples (2 bytes a sample, not 4),
                                         # only with keep_audio or after ensure_audio
    speech_power: float = 0.0            # augment.active_power of the audio (float scale)


def load_masks(root: Path, vertex_count: int) -> Dict[str, torch.Tensor]:
    path = root / "masks.json"
    m = _load_json(path)
    if int(m.get("vertex_count", -1)) != vertex_count:
        raise DatasetError(f"{path}: vertex_count {m.get('vertex_count')} != {vertex_count}")
    out = {}
    for key in ("mouth", "eyelids", "upper_face"):
        if key not in m or len(m[key]) != vertex_count:
            raise DatasetError(f"{path}: '{key}' must have {vertex_count} per-vertex weights")
        out[key] = torch.tensor(m[key], dtype=torch.float32)
    lips = m.get("lip_vertices")
    if not lips or max(lips) >= vertex_count or min(lips) < 0:
        raise DatasetError(f"{path}: 'lip_vertices' missing or out of range")
    out["lip_vertices"] = torch.tensor(lips, dtype=torch.long)
    return out


class Dataset:
    """One split of a dataset, fully cached in memory (it is small: weights and mel; with
    keep_audio also each sequence's waveform as int16, which the waveform augmentation of
    the training sampler needs)."""

    def __init__(self, root, split: Optional[str], cfg: Config,
                 face: Optional[FaceModel] = None, facekit: Optional[str] = None,
                 progress: bool = False, keep_audio: bool = False):
        root, implied = split_root(root)
        split = split or implied
        if split is None:
            raise DatasetError(f"{root}: no split given")
        self.root, self.split = root, split
        self.info = _load_json(root / "dataset.json")
        info_path = root / "dataset.json"
        fv = self.info.get("format_version")
        if fv != DATASET_FORMAT_VERSION:
            raise DatasetError(f"{info_path}: format_version {fv!r}, this reader understands "
                               f"{DATASET_FORMAT_VERSION}")
        for key, want in (("sample_rate", cfg.mel.sample_rate), ("fps", cfg.model.fps)):
            if self.info.get(key) != want:
                raise DatasetError(f"{info_path}: {key} {self.info.get(key)!r}, expected {want}")
        self.vertex_count = int(self.info.get("vertex_count", -1))
        if self.vertex_count != cfg.model.vertex_count:
            raise DatasetError(f"{info_path}: vertex_count {self.vertex_count} but the model "
                               f"config expects {cfg.model.vertex_count}")
        self.face = face if face is not None else FaceModel(facekit, self.vertex_count)
        if self.face.vertex_count != self.vertex_count:
            raise DatasetError(f"{info_path}: vertex_count {self.vertex_count} != face model's "
                               f"{self.face.vertex_count}")
        names = self.info.get("expression_names", [])
        if self.face.expression_names and names != self.face.expression_names:
            raise DatasetError(f"{info_path}: expression_names differ from the face model's "
                               f"{self.face.path / 'expressions.txt'}")
        self.n_weights = len(names) if names else int(self.face.expressions.shape[0])
        tc = self.info.get("triangle_count")
        if tc is not None and int(tc) != self.face.fingerprint["triangle_count"]:
            raise DatasetError(f"{info_path}: triangle_count {tc} != "
                               f"{self.face.fingerprint['triangle_count']} of the face model")
        self.masks = load_masks(root, self.vertex_count)
        seq_names = self.info.get("splits", {}).get(split)
        if seq_names is None:
            raise DatasetError(f"{info_path}: no split '{split}'")
        self.mel_cfg = cfg.mel
        self.fps = cfg.model.fps
        self.keep_audio = keep_audio
        it = seq_names
        if progress:
            from tqdm import tqdm
            it = tqdm(seq_names, desc=f"load {split}", leave=False)
        self.sequences: List[Sequence] = [self._load_seq(root / split / n) for n in it]
        if not self.sequences:
            raise DatasetError(f"{info_path}: split '{split}' is empty")
        self._faces: Dict[int, torch.Tensor] = {}

    def _load_seq(self, path: Path) -> Sequence:
        meta = _load_json(path / "meta.json")
        wpath = path / "weights.f32"
        if not wpath.is_file():
            raise DatasetError(f"{wpath}: missing")
        raw = np.fromfile(wpath, dtype="<f4")
        if raw.size == 0 or raw.size % self.n_weights:
            raise DatasetError(f"{wpath}: {raw.size * 4} bytes is not T x {self.n_weights} float32")
        weights = raw.reshape(-1, self.n_weights)
        if not np.isfinite(weights).all():
            raise DatasetError(f"{wpath}: non-finite weights")
        t = weights.shape[0]
        if int(meta.get("frames", -1)) != t:
            raise DatasetError(f"{path / 'meta.json'}: frames {meta.get('frames')} but "
                               f"{wpath} has {t}")
        apath = path / "audio.wav"
        if not apath.is_file():
            raise DatasetError(f"{apath}: missing")
        try:
            samples, rate = read_wav(apath)
        except ValueError as e:
            raise DatasetError(str(e)) from e
        if rate != self.mel_cfg.sample_rate:
            raise DatasetError(f"{apath}: {rate} Hz, expected {self.mel_cfg.sample_rate}")
        t_audio = (self.fps * samples.shape[0]) // rate
        if t_audio != t:
            raise DatasetError(f"{apath}: {samples.shape[0]} samples give {t_audio} frames, "
                               f"{wpath} has {t}")
        ident = np.asarray(meta.get("identity", []), dtype=np.float32)
        if ident.ndim != 1 or ident.size == 0 or ident.size > self.face.identities.shape[0]:
            raise DatasetError(f"{path / 'meta.json'}: 'identity' must be a list of at most "
                               f"{self.face.identities.shape[0]} coefficients")
        audio, power = None, 0.0
        if self.keep_audio:
            audio = np.round(samples * 32768.0).astype(np.int16)   # exact: samples = int/32768
            power = active_power(samples, rate)
        return Sequence(path.name, path, int(meta.get("identity_id", -1)), ident,
                        torch.from_numpy(weights.copy()), log_mel(samples, self.mel_cfg), t,
                        audio, power)

    def ensure_audio(self) -> None:
        """Reads the waveform of every sequence loaded without it (keep_audio false)."""
        for k, s in enumerate(self.sequences):
            if s.audio is None:
                apath = s.path / "audio.wav"
                try:
                    samples, rate = read_wav(apath)
                except (ValueError, FileNotFoundError) as e:
                    raise DatasetError(f"{apath}: {e}") from e
                self.sequences[k] = dataclasses.replace(
                    s, audio=np.round(samples * 32768.0).astype(np.int16),
                    speech_power=active_power(samples, rate))

    # -- meshes -------------------------------------------------------------------------
    def template(self, i: int) -> torch.Tensor:
        """[V, 3] neutral face of sequence i's person (cached per identity)."""
        s = self.sequences[i]
        key = s.identity_id if s.identity_id >= 0 else -1 - i
        if key not in self._faces:
            self._faces[key] = self.face.identity_face(s.identity)
        return self._faces[key]

    def meshes(self, i: int, t0: int = 0, t1: Optional[int] = None) -> torch.Tensor:
        s = self.sequences[i]
        return self.face.compose(self.template(i), s.weights[t0:t1])

    def meshes_at(self, i: int, frames: np.ndarray) -> torch.Tensor:
        """Meshes of sequence i at fractional visual frames (float, within [0, T-1]): the
        blendshape weights interpolated linearly between the neighbouring frames (a mesh is
        linear in its weights, so this is the linear interpolation of the meshes)."""
        s = self.sequences[i]
        f = np.clip(np.asarray(frames, dtype=np.float64), 0.0, s.frames - 1)
        lo = np.floor(f).astype(np.int64)
        hi = np.minimum(lo + 1, s.frames - 1)
        a = torch.from_numpy((f - lo).astype(np.float32))[:, None]
        w = s.weights[torch.from_numpy(lo)] * (1 - a) + s.weights[torch.from_numpy(hi)] * a
        return self.face.compose(self.template(i), w)

    def __len__(self):
        return len(self.sequences)

    def join(self, other: "Dataset") -> None:
        """Appends other's sequences to this split (more training people from another
        dataset of the same face model and masks). Other's people stay other people: their
        identity ids are moved past this dataset's, as two datasets number theirs alike."""
        where = f"{other.root / other.split} joining {self.root / self.split}"
        if other.n_weights != self.n_weights or other.vertex_count != self.vertex_count:
            raise DatasetError(f"{where}: another face model ({other.vertex_count} vertices, "
                               f"{other.n_weights} weights; here {self.vertex_count}, "
                               f"{self.n_weights})")
        for k, v in self.masks.items():
            if not torch.equal(v, other.masks[k]):
                raise DatasetError(f"{other.root / 'masks.json'}: '{k}' differs from "
                                   f"{self.root / 'masks.json'}")
        offset = 1 + max([s.identity_id for s in self.sequences] + [-1])
        for s in other.sequences:
            self.sequences.append(dataclasses.replace(
                s, identity_id=s.identity_id + offset if s.identity_id >= 0 else -1))


def padded_mel(mel: torch.Tensor, m0: int, length: int, cfg: MelConfig,
               context_frames: int) -> torch.Tensor:
    """Rows m0 - context_frames ... of `mel`, `length` of them, silence outside [0, M)."""
    out = torch.full((length, mel.shape[1]), silence_value(cfg))
    start = m0 - context_frames
    a, b = max(start, 0), min(start + length, mel.shape[0])
    if b > a:
        out[a - start: b - start] = mel[a:b]
    return out


def babble_sources(ds: Dataset, i: int, cache: Dict[int, List[np.ndarray]]
                   ) -> List[np.ndarray]:
    """The waveforms babble for sequence i is made of: every other person's sequences, or
    every other sequence when the dataset has one person (cache: per person, reused)."""
    seqs = ds.sequences
    key = seqs[i].identity_id
    if key in cache:
        return cache[key]
    other = [s.audio for s in seqs if s.identity_id != key] if key >= 0 else []
    if not other:
        return [s.audio for j, s in enumerate(seqs) if j != i]
    cache[key] = other
    return other


class SegmentSampler:
    """Random training segments: meshes composed on the fly, the mel window each segment's
    audio encoder pass needs (one pass per segment, not per frame), templates once per
    segment.

    With `augment`, each segment's audio is augmented with values drawn from the sampler's
    generator (or the one passed to batch), in this order per segment:
    1. waveform effects (cfg.train.aug_wave and aug_*; augment.draw_plan): a segment that
       draws any gets the log-mel of its degraded audio window, computed from the
       sequence's waveform (kept as int16, Dataset.ensure_audio), instead of rows of the
       precomputed clean mel; with babble, the other talkers are other sequences of the
       dataset (other people's where there are);
    2. the mel-domain vocal tract length and level (cfg.train.aug_warp, aug_gain_db;
       mel.augment_log_mel), on whichever mel step 1 gave.
    With aug_wave false nothing is drawn for 1, so the batches are exactly those of the
    mel-only augmentation.

    Speed perturbation by a factor s keeps audio and meshes aligned by resampling both into
    one sped-up world at the same 30 fps: its audio is y(n) = x(n s) (augment.speed_resample,
    the original's time t is at t / s), and its visual frame u, shown at time u / 30, is the
    original's fractional frame u s, whose mesh is the linear interpolation of the
    neighbouring frames' weights (Dataset.meshes_at). The segment is frames u0 .. u0+seg-1 of
    that world with u0 = round(t0 / s) (t0: the drawn start), kept inside the sequence;
    its mel windows are then computed exactly as for clean audio (visual_to_mel of u), so
    mel_end, the model's frame mapping and the segment length are unchanged. A sequence
    too short for the segment at that speed is not sped up. (The alternative, meshes at
    the original frames and the audio windows at scaled times, would feed the model visual
    frames 1/(30 s) apart, which it never sees at inference.)"""

    def __init__(self, ds: Dataset, cfg: Config, seed: int, rank: int = 0, world: int = 1,
                 augment: bool = False):
        self.ds, self.cfg = ds, cfg
        t = cfg.train
        self.wave = augment and bool(t.aug_wave)
        self.augment = augment and (t.aug_warp > 0 or t.aug_gain_db > 0 or self.wave)
        self.seg = cfg.train.segment
        self.ok = [i for i, s in enumerate(ds.sequences) if s.frames >= self.seg]
        if not self.ok:
            raise DatasetError(f"{ds.root / ds.split}: no sequence has {self.seg} frames")
        self.rng = np.random.default_rng([seed, rank])
        m = cfg.model
        self.ctx = audio_context_frames(cfg)
        self.window = audio_window_frames(cfg)
        self._babble: Dict[int, List[np.ndarray]] = {}
        if self.wave:
            check_config(t)
            ds.ensure_audio()

    def batch(self, batch: int, rng: Optional[np.random.Generator] = None):
        rng = rng or self.rng
        idx = rng.choice(self.ok, size=batch)
        return self.make(idx, [int(rng.integers(0, self.ds.sequences[i].frames - self.seg + 1))
                               for i in idx], rng if self.augment else None)

    def babble_sources(self, i: int) -> List[np.ndarray]:
        return babble_sources(self.ds, i, self._babble)

    def _wave_segment(self, i: int, t0: int, plan, tt: torch.Tensor):
        """(mel window, mel frames of visual frames, meshes) of the segment of sequence i
        from visual frame t0 with the waveform effects of `plan` (see the class)."""
        s, cm = self.ds.sequences[i], self.cfg.mel
        speed = plan.speed
        u0 = t0
        if speed != 1.0:
            u_max = int(math.floor((s.frames - 1) / speed)) - (self.seg - 1)
            if u_max < 0:
                speed = 1.0
            else:
                u0 = min(max(int(round(t0 / speed)), 0), u_max)
        m = visual_to_mel(tt + u0, self.cfg.model.fps, cm)
        m0 = int(m[0])
        length = int(m[-1]) - m0 + self.window
        # Samples whose log_mel frames 3 .. are mel rows m0 - ctx ...: log_mel's frame k is
        # centred on its input's sample hop * k, so the input starts 3 hops (> half a
        # window) before the first row's centre and every kept frame sees real samples.
        a = cm.hop * (m0 - self.ctx) - 3 * cm.hop
        n = cm.hop * (length + 2) + cm.win_length // 2
        pre = plan.preroll(cm.sample_rate)
        total = pre + n + POSTROLL
        if speed != 1.0:
            src = speed_resample(s.audio, speed, a - pre, total)
        else:
            src = np.zeros(total, dtype=np.float32)
            lo, hi = max(a - pre, 0), min(a - pre + total, s.audio.shape[0])
            if hi > lo:
                src[lo - (a - pre): hi - (a - pre)] = s.audio[lo:hi] / np.float32(32768.0)
        babble = self.babble_sources(i) if plan.noise == "babble" else ()
        y = apply_plan(plan, src, babble, s.speech_power, cm.sample_rate)[pre: pre + n]
        x = log_mel(y, cm)[3:]
        meshes = (self.ds.meshes(i, u0, u0 + self.seg) if speed == 1.0 else
                  self.ds.meshes_at(i, (tt.numpy() + u0) * speed))
        return x, m, meshes

    def make(self, idx, starts, augment_rng: Optional[np.random.Generator] = None):
        """The segments of sequences `idx` from visual frames `starts`; with `augment_rng`,
        each segment's audio augmented (see the class)."""
        fps = self.cfg.model.fps
        mels, ends, meshes, temps = [], [], [], []
        tt = torch.arange(self.seg)
        t = self.cfg.train
        for i, t0 in zip(idx, starts):
            plan = None
            if augment_rng is not None and self.wave:
                plan = draw_plan(augment_rng, t, babble_ok=len(self.ds.sequences) > 1)
            if plan is not None:
                x, m, mesh = self._wave_segment(int(i), int(t0), plan, tt)
                m0 = int(m[0])
            else:
                m = visual_to_mel(tt + t0, fps, self.cfg.mel)
                m0 = int(m[0])
                length = int(m[-1]) - m0 + self.window
                x = padded_mel(self.ds.sequences[i].mel, m0, length, self.cfg.mel, self.ctx)
                mesh = self.ds.meshes(i, t0, t0 + self.seg)
            if augment_rng is not None and (t.aug_warp > 0 or t.aug_gain_db > 0):
                x = augment_log_mel(x, float(augment_rng.uniform(1 - t.aug_warp, 1 + t.aug_warp)),
                                    float(augment_rng.uniform(-t.aug_gain_db, t.aug_gain_db)),
                                    self.cfg.mel)
            mels.append(x)
            ends.append(m - m0 + self.window - 1)
            meshes.append(mesh)
            temps.append(self.ds.template(i))
        lmax = max(x.shape[0] for x in mels)
        mel = torch.stack([torch.cat([x, torch.full((lmax - x.shape[0], x.shape[1]),
                                                    silence_value(self.cfg.mel))]) for x in mels])
        return {"mel": mel, "mel_end": torch.stack(ends), "meshes": torch.stack(meshes),
                "template": torch.stack(temps), "index": torch.as_tensor(np.asarray(idx))}


def audio_context_frames(cfg: Config) -> int:
    """Mel frames before the aligned frame in a code's window (500 ms -> 50)."""
    return cfg.model.context_ms * cfg.mel.sample_rate // (1000 * cfg.mel.hop)


def audio_lookahead_frames(cfg: Config) -> int:
    """Mel frames after the aligned frame (100 ms -> 10)."""
    return cfg.model.lookahead_ms * cfg.mel.sample_rate // (1000 * cfg.mel.hop)


def audio_window_frames(cfg: Config) -> int:
    return audio_context_frames(cfg) + audio_lookahead_frames(cfg) + 1


def sequence_mel(seq_mel: torch.Tensor, frames: int, cfg: Config) -> Tuple[torch.Tensor, torch.Tensor]:
    """Whole-sequence padded mel and the window end index of every visual frame."""
    m = visual_to_mel(torch.arange(frames), cfg.model.fps, cfg.mel)
    w = audio_window_frames(cfg)
    length = int(m[-1]) + w
    return (padded_mel(seq_mel, 0, length, cfg.mel, audio_context_frames(cfg)), m + w - 1)


def vertex_stats(ds: Dataset, max_frames: int, seed: int, displacement: bool = False
                 ) -> Tuple[torch.Tensor, torch.Tensor]:
    """Per-vertex, per-coordinate mean and std [V, 3] over (a sample of) training frames;
    displacement: of mesh - the person's template (the expression encoder's input)."""
    rng = np.random.default_rng(seed)
    total = sum(s.frames for s in ds.sequences)
    keep = min(1.0, max_frames / max(total, 1))
    s1 = torch.zeros(ds.vertex_count, 3, dtype=torch.float64)
    s2 = torch.zeros_like(s1)
    n = 0
    for i, s in enumerate(ds.sequences):
        sel = np.nonzero(rng.random(s.frames) < keep)[0]
        if sel.size == 0:
            continue
        x = ds.face.compose(ds.template(i), s.weights[torch.as_tensor(sel)]).double()
        if displacement:
            x = x - ds.template(i).double()
        s1 += x.sum(0)
        s2 += (x * x).sum(0)
        n += sel.size
    mean = s1 / max(n, 1)
    std = (s2 / max(n, 1) - mean * mean).clamp_min(0).sqrt()
    # Floor: 1 % of the mean std for meshes; 10 % for displacements, so that vertices
    # that hardly move are not blown up to unit variance.
    std = std.clamp_min(max(1e-3, float(std.mean()) * (0.1 if displacement else 1e-2)))
    return mean.float(), std.float()
