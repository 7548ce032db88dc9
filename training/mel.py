"""Log-mel front end, a torch transcription of THE SPECIFICATION at the top of
inference/include/mt/inference/mel.h (the C++ MelSpectrogram / StreamingMel):

periodic Hann(800) centred (offset 112) in a 1024-point frame, frame t centred on sample
t*160 with zeros to the left of sample 0, |rfft|^2, HTK triangular filters (82 edge points
equally spaced in HTK mel from f_min=55 Hz to f_max=8000 Hz, filter m rises from c_m to 1 at
c_{m+1} and falls to c_{m+2}, linear in Hz, no area normalisation), L = ln(M + 1e-6), and
frames t = 0 .. floor((N - 400) / 160) only (every frame whose window lies in the input).
The filterbank and spectrum are computed in float64 and the result rounded to float32.

Frame mapping (visual frames at `fps`, mel frames at sample_rate/hop = 100 Hz): visual frame
t shows time t/fps, mel frame j is centred on time j*hop/sample_rate, and visual frame t is
aligned with mel frame `visual_to_mel(t) = round(t * 100 / 30)` (integer arithmetic below).
"""
from __future__ import annotations

import math
import struct
import wave
from pathlib import Path

import numpy as np
import torch

from .config import MelConfig


def hz_to_mel_htk(hz):
    return 2595.0 * np.log10(1.0 + np.asarray(hz, dtype=np.float64) / 700.0)


def mel_to_hz_htk(mel):
    return 700.0 * (10.0 ** (np.asarray(mel, dtype=np.float64) / 2595.0) - 1.0)


def mel_edges_hz(cfg: MelConfig = MelConfig()) -> np.ndarray:
    """The n_mels + 2 filter edge frequencies c_i (Hz); c_0 = f_min, c_last = f_max exactly."""
    edges = np.linspace(hz_to_mel_htk(cfg.f_min), hz_to_mel_htk(cfg.f_max), cfg.n_mels + 2)
    c = mel_to_hz_htk(edges)
    c[0], c[-1] = cfg.f_min, cfg.f_max
    return c


def mel_filterbank(cfg: MelConfig = MelConfig()) -> torch.Tensor:
    """[n_fft/2+1, n_mels] float64 triangular HTK filters, no normalisation."""
    n_bins = cfg.n_fft // 2 + 1
    f = np.arange(n_bins, dtype=np.float64) * cfg.sample_rate / cfg.n_fft
    c = mel_edges_hz(cfg)
    lo, mid, hi = c[:-2][None, :], c[1:-1][None, :], c[2:][None, :]
    up = (f[:, None] - lo) / (mid - lo)
    down = (hi - f[:, None]) / (hi - mid)
    fb = np.maximum(0.0, np.minimum(up, down))
    return torch.from_numpy(fb)


def frame_count(n_samples: int, cfg: MelConfig = MelConfig()) -> int:
    half = cfg.win_length // 2
    return 0 if n_samples < half else (n_samples - half) // cfg.hop + 1


_FB_CACHE = {}


def log_mel(samples, cfg: MelConfig = MelConfig()) -> torch.Tensor:
    """samples: 1-D float array/tensor (16 kHz, nominally [-1, 1]) -> [T, n_mels] float32."""
    x = torch.as_tensor(np.asarray(samples, dtype=np.float64) if not torch.is_tensor(samples)
                        else samples.double())
    n = x.shape[0]
    t_count = frame_count(n, cfg)
    if t_count == 0:
        return torch.zeros(0, cfg.n_mels, dtype=torch.float32)
    half = cfg.win_length // 2
    padded = torch.cat([torch.zeros(half, dtype=torch.float64), x])
    frames = padded.unfold(0, cfg.win_length, cfg.hop)[:t_count]           # [T, 800]
    j = torch.arange(cfg.win_length, dtype=torch.float64)
    window = 0.5 - 0.5 * torch.cos(2.0 * math.pi * j / cfg.win_length)    # periodic Hann
    off = (cfg.n_fft - cfg.win_length) // 2
    buf = torch.nn.functional.pad(frames * window, (off, cfg.n_fft - cfg.win_length - off))
    power = torch.fft.rfft(buf, n=cfg.n_fft, dim=-1).abs() ** 2             # [T, 513]
    key = tuple(vars(cfg).items())
    if key not in _FB_CACHE:
        _FB_CACHE[key] = mel_filterbank(cfg)
    mel = power @ _FB_CACHE[key]
    return torch.log(mel + cfg.log_offset).float()


def silence_value(cfg: MelConfig = MelConfig()) -> float:
    """log-mel of digital silence in every band: ln(log_offset) = -13.8155."""
    return float(np.float32(math.log(cfg.log_offset)))


def visual_to_mel(t, fps: int = 30, cfg: MelConfig = MelConfig()):
    """Mel frame aligned with visual frame t: round(t * (sample_rate/hop) / fps), exactly,
    in integers (for 30 fps: 0, 3, 7, 10, 13, 17, ...). Works on ints and int tensors."""
    num = 2 * cfg.sample_rate
    den = 2 * cfg.hop * fps
    return (t * num + cfg.hop * fps) // den


def read_wav(path) -> np.ndarray:
    """16-bit PCM mono WAV -> float32 samples / 32768. Raises ValueError naming the file."""
    path = Path(path)
    try:
        with wave.open(str(path), "rb") as w:
            if w.getsampwidth() != 2 or w.getnchannels() != 1:
                raise ValueError(f"{path}: expected 16-bit mono PCM, got "
                                 f"{8 * w.getsampwidth()}-bit {w.getnchannels()} channels")
            rate = w.getframerate()
            data = w.readframes(w.getnframes())
    except (wave.Error, EOFError, struct.error) as e:
        raise ValueError(f"{path}: not a readable PCM WAV file ({e})") from e
    samples = np.frombuffer(data, dtype="<i2").astype(np.float32) / 32768.0
    return samples, rate


def write_wav(path, samples: np.ndarray, rate: int = 16000) -> None:
    pcm = np.clip(np.round(np.asarray(samples) * 32767.0), -32768, 32767).astype("<i2")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm.tobytes())


def augment_log_mel(x: torch.Tensor, alpha: float, gain_db: float,
                    cfg: MelConfig = MelConfig()) -> torch.Tensor:
    """A training-time speaker and level change of a log-mel [T, n_mels] (ln(mel + offset)).

    Vocal tract length perturbation (Jaitly and Hinton, "Vocal Tract Length Perturbation
    (VTLP) improves speech recognition", ICML 2013 workshop): the spectrum's frequency axis is
    scaled by `alpha`, so formants (and harmonics) move by that factor, as between a longer and
    a shorter vocal tract. Done here on the mel bands: band k takes the value the unwarped
    spectrum has at centre_k / alpha, interpolated linearly in log power between band centres
    (held at the first and last band outside them). Then the power is multiplied by
    10^(gain_db / 10), exactly in the ln(mel + offset) domain, so silence stays silence.
    """
    out = x
    if alpha != 1.0:
        centres = mel_edges_hz(cfg)[1:-1]
        pos = np.interp(centres / alpha, centres, np.arange(cfg.n_mels, dtype=np.float64))
        i0 = np.floor(pos).astype(np.int64)
        i1 = np.minimum(i0 + 1, cfg.n_mels - 1)
        w = torch.from_numpy(pos - i0).to(x.dtype)
        out = out[:, i0] * (1 - w) + out[:, i1] * w
    if gain_db != 0.0:
        g = 10.0 ** (gain_db / 10.0)
        power = torch.clamp(torch.exp(out) - cfg.log_offset, min=0.0)
        out = torch.log(power * g + cfg.log_offset)
    return out
