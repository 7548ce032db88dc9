"""Waveform augmentation: training audio that sounds like a headset microphone in a room.

Pure functions on float32 waveforms (16 kHz unless `sr` says otherwise). Every random one
takes an explicit `np.random.Generator`; nothing reads a global generator, so the same
generator state gives the same bytes.

  effect            function                     method (reference)
  white noise       white_noise                  Gaussian samples
  pink noise        pink_noise                   1/f power by spectral shaping of random
                                                 Fourier coefficients (Timmer & Koenig 1995)
  babble            babble                       sum of 3-6 other utterances at random
                                                 offsets (Krishnamurthy & Hansen 2009)
  noise at an SNR   add_noise, active_power      SNR against the active speech level (a
                                                 simplified ITU-T P.56 level)
  reverberation     reverb_ir, convolve          sparse early reflections + exponentially
                                                 decaying Gaussian tail (Polack's model),
                                                 RT60 as in Schroeder 1965
  band limits       telephone, wideband          ITU-T G.712 (300-3400 Hz) and G.722 /
                                                 Bluetooth HFP mSBC (50 Hz - ~7-8 kHz) pass
                                                 bands, raised-cosine edges
  microphone EQ     spectral_tilt, peaking_eq    dB/octave slope; RBJ Audio EQ Cookbook
                                                 peaking biquad's magnitude
  clipping          hard_clip                    the peak clipped a few dB down
  level             gain                         dB
  speed             speed_resample               band-limited (windowed-sinc) resampling
                                                 (J. O. Smith, "Digital Audio Resampling");
                                                 speed perturbation as Ko et al. 2015

The filters are zero-phase (a gain on the spectrum of the zero-padded signal), so no effect
but the reverberation's tail moves anything in time: a visual frame stays aligned with its
audio. The training sampler (data.SegmentSampler) draws a `WavePlan` per segment with
`draw_plan` (cfg.train.aug_*) and applies it with `apply_plan`; speed is applied by the
sampler itself, which must also resample the target meshes (see data.SegmentSampler).

Command line (from the repository root):

  /usr/bin/python3 -m training.augment --list LIST.tsv --out DIR [--snr 20 --noise babble
      --babble-from DATASET/train] [--rt60 0.4 --drr 5] [--band telephone] [--level-db -6]
      [--seed 1] [--json]
    degraded 16 kHz copies of the recordings of LIST (lines `recording<TAB>transcript`,
    paths relative to the list, `.raw` = headerless 16 kHz mono s16le, `#` comments) in DIR,
    and DIR/list.tsv with the same transcripts.
  /usr/bin/python3 -m training.augment --bench DATASET/train [--batches 30] [--step]
    ms per SegmentSampler.batch(4) with augmentation off, each effect alone and all on;
    with --step also a tiny step-1 iteration with and without.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np

SR = 16000
LN1000 = math.log(1000.0)   # amplitude ln-ratio of a 60 dB decay


def _f32(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def _fft_len(n: int) -> int:
    return 1 << max(1, int(n - 1).bit_length())


# ---------------------------------------------------------------------------------------
# Noise
def white_noise(rng: np.random.Generator, n: int) -> np.ndarray:
    """n samples of unit-variance Gaussian white noise."""
    return rng.standard_normal(n).astype(np.float32)


def pink_noise(rng: np.random.Generator, n: int, sr: int = SR,
               f_floor: float = 20.0) -> np.ndarray:
    """n samples of pink (1/f power) noise of unit RMS.

    Timmer and Koenig, "On generating power law noise", Astron. Astrophys. 300, 707 (1995):
    each Fourier coefficient gets independent Gaussian real and imaginary parts with standard
    deviation proportional to sqrt(S(f)), here S(f) = 1/max(f, f_floor) (the floor keeps the
    lowest bins finite), DC zero; the inverse real FFT is the series."""
    m = _fft_len(n)
    f = np.arange(m // 2 + 1) * (sr / m)
    amp = 1.0 / np.sqrt(np.maximum(f, f_floor))
    amp[0] = 0.0
    spec = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * amp
    x = np.fft.irfft(spec, m)[:n]
    return _f32(x / max(float(np.sqrt(np.mean(x * x))), 1e-12))


def _window(audio: np.ndarray, start: int, n: int) -> np.ndarray:
    """audio[start : start + n] as float32 (int16 scaled by 1/32768), zeros outside."""
    out = np.zeros(n, dtype=np.float32)
    a, b = max(start, 0), min(start + n, audio.shape[0])
    if b > a:
        seg = audio[a:b]
        out[a - start: b - start] = seg / 32768.0 if seg.dtype == np.int16 else seg
    return out


def active_power(x: np.ndarray, sr: int = SR, frame_ms: float = 20.0,
                 floor_db: float = 30.0) -> float:
    """Mean power of the active part of x: of the frame_ms frames whose power is within
    floor_db of the loudest frame's. A simplified active speech level (ITU-T P.56 measures
    the level over the time the envelope is above a threshold); pauses do not lower it, so
    an SNR against it means the same for a talkative and a slow utterance. 0 for silence."""
    x = np.asarray(x, dtype=np.float64)
    n = max(1, int(sr * frame_ms / 1000))
    k = x.shape[0] // n
    if k == 0:
        return float(np.mean(x * x)) if x.size else 0.0
    p = (x[: k * n].reshape(k, n) ** 2).mean(1)
    top = float(p.max())
    if top <= 0.0:
        return 0.0
    return float(p[p >= top * 10.0 ** (-floor_db / 10.0)].mean())


def babble(rng: np.random.Generator, sources: Sequence[np.ndarray], n: int,
           talkers: int) -> np.ndarray:
    """n samples of babble of unit RMS: the sum of `talkers` utterances drawn from `sources`
    (with replacement; int16 or float arrays), each from a random offset (wrapping round a
    shorter one) and scaled to the same active level, so no one talker stands out.
    Babble as a sum of a few concurrent talkers: Krishnamurthy and Hansen, "Babble noise:
    modeling, analysis, and applications", IEEE TASLP 17(7), 2009 (speech-like and
    non-stationary for few talkers, noise-like for many)."""
    if not sources or talkers < 1:
        raise ValueError("babble needs at least one source utterance and one talker")
    out = np.zeros(n, dtype=np.float64)
    for _ in range(talkers):
        src = sources[int(rng.integers(0, len(sources)))]
        off = int(rng.integers(0, max(1, src.shape[0])))
        x = np.take(src, off + np.arange(n), mode="wrap").astype(np.float64)
        if src.dtype == np.int16:
            x /= 32768.0
        p = active_power(x)
        if p > 0:
            out += x / math.sqrt(p)
    rms = float(np.sqrt(np.mean(out * out)))
    return _f32(out / rms) if rms > 0 else _f32(out)


def add_noise(x: np.ndarray, noise: np.ndarray, snr_db: float,
              ref_power: Optional[float] = None) -> np.ndarray:
    """x + noise scaled so that 10 log10(ref_power / mean(scaled noise^2)) = snr_db.
    ref_power: the signal power the SNR refers to (default mean(x^2); the sampler passes the
    utterance's active_power, so a segment in a pause gets its utterance's noise, not
    none). x unchanged when the signal or the noise is silent."""
    x = _f32(x)
    noise = np.asarray(noise, dtype=np.float64)[: x.shape[0]]
    ps = float(np.mean(x.astype(np.float64) ** 2)) if ref_power is None else float(ref_power)
    pn = float(np.mean(noise * noise))
    if ps <= 0.0 or pn <= 0.0:
        return x.copy()
    scale = math.sqrt(ps / (pn * 10.0 ** (snr_db / 10.0)))
    return _f32(x + scale * noise)


# ---------------------------------------------------------------------------------------
# Reverberation
def reverb_ir(rng: np.random.Generator, rt60: float, drr_db: float, sr: int = SR,
              early_ms: float = 50.0, early_taps=(3, 8)) -> np.ndarray:
    """A synthetic room impulse response of rt60 s, its direct sound h[0] = 1 first.

    Polack's statistical model (J.-D. Polack, "Playing billiards in the concert hall", Appl.
    Acoust. 38, 1993; as used by Lehmann and Johansson, JASA 124(1), 2008): after the direct
    sound the response is Gaussian noise under an exponential envelope exp(-3 ln(10) t /
    rt60), i.e. an energy decay of 60 dB in rt60 seconds, the definition of RT60 that
    Schroeder's backward integration measures (M. R. Schroeder, "New method of measuring
    reverberation time", JASA 37, 1965). Before the diffuse tail dominates, a few sparse
    early reflections: `early_taps` (3-8) taps at delays uniform in 1 ms .. early_ms, random
    sign, 3-8 times the envelope at their delay. The tail starts at 1 ms and ends at rt60
    (-60 dB). The reverberant part (everything but h[0]) is then scaled to the
    direct-to-reverberant energy ratio drr_db."""
    if not (rt60 > 0):
        raise ValueError(f"rt60 must be > 0 s, got {rt60}")
    n = max(int(round(rt60 * sr)), int(early_ms * sr / 1000) + 2)
    t = np.arange(n) / sr
    env = np.exp(-LN1000 * t / rt60)
    rev = rng.standard_normal(n) * env
    rev[: max(1, int(0.001 * sr))] = 0.0
    k = int(rng.integers(early_taps[0], early_taps[1] + 1))
    delays = rng.integers(max(1, int(0.001 * sr)), int(early_ms * sr / 1000) + 1, size=k)
    amps = rng.uniform(3.0, 8.0, size=k) * rng.choice([-1.0, 1.0], size=k)
    np.add.at(rev, delays, amps * env[delays])
    rev[0] = 0.0
    e = float(np.sum(rev * rev))
    rev *= math.sqrt(10.0 ** (-drr_db / 10.0) / e)
    rev[0] = 1.0
    return _f32(rev)


def convolve(x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Causal linear convolution (x * h)[:len(x)] by FFT: the output's sample n is the
    input up to n filtered by h (the reverberation tail of a segment's start needs audio
    before it: the caller passes that pre-roll)."""
    n = x.shape[0] + h.shape[0] - 1
    m = _fft_len(n)
    y = np.fft.irfft(np.fft.rfft(x, m) * np.fft.rfft(h, m), m)[: x.shape[0]]
    return _f32(y)


# ---------------------------------------------------------------------------------------
# Band limits and microphone colouring (zero-phase spectral gains)
def _spectral_gain(x: np.ndarray, gain_of_hz, sr: int, pad: int = 2048) -> np.ndarray:
    """x filtered by the real, zero-phase gain gain_of_hz(f) (f in Hz, array), as a product
    with the spectrum of x zero-padded by at least `pad` samples, so the filter's impulse
    response (short: smooth gains) is a linear convolution, not a circular one."""
    n = x.shape[0]
    m = _fft_len(n + pad)
    f = np.arange(m // 2 + 1) * (sr / m)
    return _f32(np.fft.irfft(np.fft.rfft(x, m) * gain_of_hz(f), m)[:n])


def _raised_cosine(f: np.ndarray, f0: float, f1: float) -> np.ndarray:
    """0 at f <= f0, 1 at f >= f1, half a cosine between (f1 < f0: the falling edge)."""
    if f1 > f0:
        u = np.clip((f - f0) / (f1 - f0), 0.0, 1.0)
    else:
        u = np.clip((f0 - f) / (f0 - f1), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def band_pass(x: np.ndarray, lo_hz: float, hi_hz: float, sr: int = SR,
              edge_hz: float = 100.0) -> np.ndarray:
    """Zero-phase band pass: nothing at f <= lo_hz or f >= hi_hz, unity gain from lo_hz +
    edge_hz to hi_hz - edge_hz, raised-cosine edges inside the band (lo_hz 0: no high pass)."""
    def g(f):
        up = _raised_cosine(f, lo_hz, lo_hz + edge_hz) if lo_hz > 0 else 1.0
        return up * _raised_cosine(f, hi_hz, hi_hz - edge_hz)
    return _spectral_gain(x, g, sr)


def telephone(x: np.ndarray, sr: int = SR) -> np.ndarray:
    """The narrow-band telephone channel, 300-3400 Hz (ITU-T G.712's pass band): no energy
    left below 300 Hz or above 3400 Hz, 100 Hz edges inside."""
    return band_pass(x, 300.0, 3400.0, sr, 100.0)


def wideband(x: np.ndarray, cutoff_hz: float = 7000.0, sr: int = SR) -> np.ndarray:
    """A wide-band voice channel (ITU-T G.722 50-7000 Hz; Bluetooth HFP's mSBC at 16 kHz
    ends at ~7-8 kHz): high pass at 50 Hz (50 Hz edge), low pass ending at cutoff_hz
    (300 Hz edge)."""
    return _spectral_gain(x, lambda f: _raised_cosine(f, 50.0, 100.0)
                          * _raised_cosine(f, cutoff_hz, cutoff_hz - 300.0), sr)


def spectral_tilt(x: np.ndarray, db_per_octave: float, sr: int = SR,
                  ref_hz: float = 1000.0, floor_hz: float = 50.0) -> np.ndarray:
    """A microphone's spectral slope: gain db_per_octave * log2(f / ref_hz) dB (unity at
    ref_hz; frequencies below floor_hz get floor_hz's gain)."""
    def g(f):
        return 10.0 ** (db_per_octave * np.log2(np.maximum(f, floor_hz) / ref_hz) / 20.0)
    return _spectral_gain(x, g, sr)


def peaking_eq(x: np.ndarray, f0_hz: float, gain_db: float, q: float,
               sr: int = SR) -> np.ndarray:
    """A resonance or dip of a microphone or headset: the magnitude response of the peaking
    EQ biquad of R. Bristow-Johnson's "Audio EQ Cookbook" (A = 10^(gain/40), w0 = 2 pi f0 /
    sr, alpha = sin(w0) / 2Q; b = [1 + alpha A, -2 cos w0, 1 - alpha A], a = [1 + alpha / A,
    -2 cos w0, 1 - alpha / A]), applied with zero phase."""
    a_ = 10.0 ** (gain_db / 40.0)
    w0 = 2.0 * math.pi * f0_hz / sr
    alpha = math.sin(w0) / (2.0 * q)
    b = np.array([1 + alpha * a_, -2 * math.cos(w0), 1 - alpha * a_])
    a = np.array([1 + alpha / a_, -2 * math.cos(w0), 1 - alpha / a_])

    def g(f):
        z = np.exp(-1j * 2.0 * math.pi * f / sr)
        return np.abs((b[0] + b[1] * z + b[2] * z * z) / (a[0] + a[1] * z + a[2] * z * z))
    return _spectral_gain(x, g, sr)


# ---------------------------------------------------------------------------------------
# Level
def hard_clip(x: np.ndarray, below_peak_db: float) -> np.ndarray:
    """x clipped at below_peak_db under its own peak |x|max (an overdriven preamp or ADC:
    only the loudest moments flatten)."""
    x = _f32(x)
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak <= 0.0:
        return x.copy()
    thr = peak * 10.0 ** (-below_peak_db / 20.0)
    return np.clip(x, -thr, thr)


def gain(x: np.ndarray, db: float) -> np.ndarray:
    return _f32(np.asarray(x, dtype=np.float32) * np.float32(10.0 ** (db / 20.0)))


# ---------------------------------------------------------------------------------------
# Speed (resampling)
_PHASES = 1024


def _sinc_table(cutoff: float, half: int) -> np.ndarray:
    """[_PHASES + 1, 2 half] windowed-sinc taps for fractional positions p / _PHASES."""
    frac = np.arange(_PHASES + 1)[:, None] / _PHASES
    k = np.arange(-half + 1, half + 1)[None, :]
    d = k - frac                                             # tap offset from the position
    w = 0.5 + 0.5 * np.cos(np.pi * np.clip(d / half, -1.0, 1.0))   # Hann
    return (cutoff * np.sinc(cutoff * d) * w).astype(np.float32)


def speed_resample(audio: np.ndarray, speed: float, start: int = 0, n: Optional[int] = None,
                   half_taps: int = 24) -> np.ndarray:
    """y[m] = x((start + m) * speed), m = 0 .. n-1, band-limited: the audio played `speed`
    times faster (shorter, higher pitched, as Ko et al., "Audio augmentation for speech
    recognition", Interspeech 2015, perturb speed). x is `audio` (int16 scaled by 1/32768,
    or float), zero outside it. Windowed-sinc interpolation (J. O. Smith, "Digital Audio
    Resampling Home Page", bandlimited interpolation): 2 half_taps Hann-windowed taps of a
    low pass at min(1, 1/speed) of the Nyquist frequency (x 0.97), so speeding up does not
    alias; fractional positions rounded to 1/1024 of a sample. n defaults to the whole
    resampled signal, floor((len - 1) / speed) + 1 samples. Sample m of y is the instant
    m / sr of the sped-up audio, i.e. (start + m) * speed / sr of the original: an event at
    original time t lands at t / speed."""
    if not (speed > 0):
        raise ValueError(f"speed must be > 0, got {speed}")
    if n is None:
        n = (audio.shape[0] - 1) // speed + 1 if audio.shape[0] else 0
    n = int(n)
    cutoff = 0.97 * min(1.0, 1.0 / speed)
    half = int(math.ceil(half_taps / cutoff * 0.97))
    table = _sinc_table(cutoff, half)
    out = np.empty(n, dtype=np.float32)
    if n == 0:
        return out
    lo = int(math.floor(start * speed)) - half                # every tap's sample, as float
    src = _window(audio, lo, int(math.floor((start + n - 1) * speed)) + half + 2 - lo)
    k = np.arange(-half + 1, half + 1)
    block = 4096
    for b0 in range(0, n, block):
        pos = (start + b0 + np.arange(min(block, n - b0), dtype=np.float64)) * speed
        base = np.floor(pos).astype(np.int64)
        ph = np.rint((pos - base) * _PHASES).astype(np.int64)
        out[b0: b0 + pos.size] = np.einsum("ij,ij->i", src[(base - lo)[:, None] + k],
                                           table[ph])
    return out


# ---------------------------------------------------------------------------------------
# Plans: what cfg.train.aug_* draws for one segment
@dataclass
class WavePlan:
    """The waveform effects of one segment, drawn by draw_plan; None/0: that effect off.
    The random signals (noise, babble talkers, impulse response) come from a generator
    seeded with `seed`, so a plan is a complete, reproducible description."""
    seed: int
    speed: float = 1.0
    rt60: Optional[float] = None
    drr_db: float = 0.0
    noise: Optional[str] = None          # "white", "pink" or "babble"
    snr_db: float = 0.0
    talkers: int = 0
    eq: Optional[str] = None             # "tilt" or "peak"
    tilt_db_oct: float = 0.0
    peak_hz: float = 1000.0
    peak_db: float = 0.0
    peak_q: float = 1.0
    clip_db: Optional[float] = None
    band: Optional[str] = None           # "telephone" or "wideband"
    lowpass_hz: float = 7000.0
    level_db: float = 0.0

    def preroll(self, sr: int = SR) -> int:
        """Samples of audio before a window that its result depends on (the reverberation
        tail), plus 2048 for the zero-phase filters' edges; the caller passes this much
        before the window and 2048 after it, and keeps the middle."""
        return (int(round(self.rt60 * sr)) if self.rt60 else 0) + 2048


POSTROLL = 2048
NOISE_KINDS = ("white", "pink", "babble")


def _uniform(v: float, lo_hi) -> float:
    lo, hi = float(lo_hi[0]), float(lo_hi[1])
    return lo + v * (hi - lo)


def check_config(t) -> None:
    """Refuses cfg.train aug_* values that draw_plan cannot use, naming the field (a
    probability outside [0, 1], a range whose low end is above its high end, a speed or
    RT60 that is not positive, noise odds that do not add up to something positive)."""
    def bad(name, why):
        raise ValueError(f"train.{name} = {getattr(t, name)!r}: {why}")
    for name in ("aug_p_clean", "aug_p_noise", "aug_p_reverb", "aug_p_telephone",
                 "aug_p_wideband", "aug_p_eq", "aug_p_clip", "aug_p_level", "aug_p_speed"):
        v = getattr(t, name)
        if not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
            bad(name, "a probability must be in [0, 1]")
    if t.aug_p_telephone + t.aug_p_wideband > 1.0:
        bad("aug_p_wideband", "aug_p_telephone + aug_p_wideband must not exceed 1")
    for name in ("aug_snr_db", "aug_rt60", "aug_drr_db", "aug_wideband_hz", "aug_peak_hz",
                 "aug_peak_q", "aug_clip_db", "aug_speed", "aug_babble_talkers"):
        v = getattr(t, name)
        if (not isinstance(v, (list, tuple)) or len(v) != 2
                or not all(isinstance(a, (int, float)) and math.isfinite(a) for a in v)
                or v[0] > v[1]):
            bad(name, "expected [low, high], finite, low <= high")
    for name in ("aug_rt60", "aug_speed", "aug_peak_q", "aug_peak_hz", "aug_babble_talkers"):
        if getattr(t, name)[0] <= 0:
            bad(name, "must be > 0")
    if not (100.0 < t.aug_wideband_hz[0] and t.aug_wideband_hz[1] <= 8000.0):
        bad("aug_wideband_hz", "a low-pass edge in (100, 8000] Hz")
    if t.aug_peak_hz[1] >= 8000.0:
        bad("aug_peak_hz", "below 8000 Hz")
    if t.aug_speed[0] < 0.5 or t.aug_speed[1] > 2.0:
        bad("aug_speed", "within [0.5, 2]")
    mix = t.aug_noise_mix
    if (not isinstance(mix, (list, tuple)) or len(mix) != 3 or min(mix) < 0
            or not sum(mix) > 0):
        bad("aug_noise_mix", "three non-negative odds (white, pink, babble), not all 0")
    for name in ("aug_tilt_db_oct", "aug_peak_db", "aug_level_db"):
        v = getattr(t, name)
        if not isinstance(v, (int, float)) or not 0.0 <= v <= 40.0:
            bad(name, "a magnitude in dB within [0, 40]")


def draw_plan(rng: np.random.Generator, t, allow_speed: bool = True,
              babble_ok: bool = True) -> Optional[WavePlan]:
    """The waveform effects of one segment from cfg.train `t` (the aug_* fields), or None
    for a clean segment. Nothing is drawn when t.aug_wave is off (so batches are exactly
    those of a config without waveform augmentation); otherwise always the same 26 values
    (whichever effects fire), so one probability does not shift another effect's draws.
    allow_speed: step 2's whole-sequence copies must keep their frame count (no speed);
    babble_ok: a dataset with one utterance has no other to babble with (pink instead)."""
    if not t.aug_wave:
        return None
    u = rng.random(9)
    v = rng.random(16)
    seed = int(rng.integers(0, 2**63 - 1))
    if u[0] < t.aug_p_clean:
        return None
    p = WavePlan(seed=seed)
    if u[1] < t.aug_p_noise:
        w = np.asarray(t.aug_noise_mix, dtype=np.float64)
        kind = NOISE_KINDS[int(np.searchsorted(np.cumsum(w) / w.sum(), v[0], side="right"))]
        p.noise = "pink" if kind == "babble" and not babble_ok else kind
        p.snr_db = _uniform(v[1], t.aug_snr_db)
        lo, hi = int(t.aug_babble_talkers[0]), int(t.aug_babble_talkers[1])
        p.talkers = min(hi, lo + int(v[2] * (hi - lo + 1)))
    if u[2] < t.aug_p_reverb:
        p.rt60 = _uniform(v[3], t.aug_rt60)
        p.drr_db = _uniform(v[4], t.aug_drr_db)
    if u[3] < t.aug_p_telephone:
        p.band = "telephone"
    elif u[3] < t.aug_p_telephone + t.aug_p_wideband:
        p.band = "wideband"
        p.lowpass_hz = _uniform(v[5], t.aug_wideband_hz)
    if u[4] < t.aug_p_eq:
        p.eq = "tilt" if v[6] < 0.5 else "peak"
        p.tilt_db_oct = (2 * v[7] - 1) * t.aug_tilt_db_oct
        p.peak_hz = float(np.exp(_uniform(v[8], np.log(t.aug_peak_hz))))
        p.peak_db = (2 * v[9] - 1) * t.aug_peak_db
        p.peak_q = _uniform(v[10], t.aug_peak_q)
    if u[5] < t.aug_p_clip:
        p.clip_db = _uniform(v[11], t.aug_clip_db)
    if u[6] < t.aug_p_level:
        p.level_db = (2 * v[12] - 1) * t.aug_level_db
    if allow_speed and u[7] < t.aug_p_speed:
        p.speed = _uniform(v[13], t.aug_speed)
    return p


def apply_plan(plan: WavePlan, x: np.ndarray, babble_sources: Sequence[np.ndarray] = (),
               ref_power: Optional[float] = None, sr: int = SR) -> np.ndarray:
    """Every effect of `plan` but speed (the caller resamples first: it changes the time
    axis), in the order of the acoustic path: the room (reverberation), ambient noise at
    the microphone (at plan.snr_db against ref_power, default x's active_power), the
    microphone's colour (EQ), its preamp's clipping, the channel's band limit, the level.
    x: float32 at sr, with plan.preroll() samples before and POSTROLL after the part the
    caller keeps. Babble needs `babble_sources` (other utterances, int16 or float)."""
    rng = np.random.default_rng(plan.seed)
    y = _f32(x)
    if ref_power is None and plan.noise is not None:
        ref_power = active_power(y, sr)
    if plan.rt60:
        y = convolve(y, reverb_ir(rng, plan.rt60, plan.drr_db, sr))
    if plan.noise is not None:
        n = y.shape[0]
        if plan.noise == "white":
            noise = white_noise(rng, n)
        elif plan.noise == "pink":
            noise = pink_noise(rng, n, sr)
        elif plan.noise == "babble":
            noise = babble(rng, babble_sources, n, plan.talkers) if babble_sources else \
                pink_noise(rng, n, sr)
        else:
            raise ValueError(f"unknown noise kind {plan.noise!r}; known: {NOISE_KINDS}")
        y = add_noise(y, noise, plan.snr_db, ref_power)
    if plan.eq == "tilt":
        y = spectral_tilt(y, plan.tilt_db_oct, sr)
    elif plan.eq == "peak":
        y = peaking_eq(y, plan.peak_hz, plan.peak_db, plan.peak_q, sr)
    if plan.clip_db is not None:
        y = hard_clip(y, plan.clip_db)
    if plan.band == "telephone":
        y = telephone(y, sr)
    elif plan.band == "wideband":
        y = wideband(y, plan.lowpass_hz, sr)
    if plan.level_db:
        y = gain(y, plan.level_db)
    return y


# ---------------------------------------------------------------------------------------
# Command line: degraded copies of a list of recordings, and the benchmark
class ListError(ValueError):
    """A line of a recording list, or the file it names, is unusable."""


def read_recording(path: Path) -> np.ndarray:
    """A recording as float32 at 16 kHz: `.raw` = headerless 16 kHz mono s16le; otherwise a
    16-bit mono PCM WAV of any rate, resampled to 16 kHz (speed_resample). ValueError naming
    the file."""
    from .mel import read_wav
    if not path.is_file():
        raise ValueError(f"{path}: missing")
    if path.suffix.lower() == ".raw":
        data = path.read_bytes()
        if len(data) % 2:
            raise ValueError(f"{path}: {len(data)} bytes is not 16-bit samples")
        return np.frombuffer(data, dtype="<i2").astype(np.float32) / 32768.0
    x, rate = read_wav(path)
    if rate <= 0:
        raise ValueError(f"{path}: sample rate {rate}")
    return x if rate == SR else speed_resample(x, rate / SR)


def read_list(path: Path) -> List[tuple]:
    """[(line number, recording path, transcript)] of a `recording<TAB>transcript` list;
    blank lines and `#` comments skipped; paths relative to the list's folder."""
    if not path.is_file():
        raise ListError(f"{path}: missing")
    out = []
    for no, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if "\t" not in line:
            raise ListError(f"{path}:{no}: expected 'recording<TAB>transcript', got {line!r}")
        rec, text = line.split("\t", 1)
        if not rec.strip():
            raise ListError(f"{path}:{no}: empty recording path")
        p = Path(rec.strip())
        out.append((no, p if p.is_absolute() else path.parent / p, text.strip()))
    if not out:
        raise ListError(f"{path}: no recordings listed")
    return out


def _babble_bank(split_dir: str, rng: np.random.Generator, count: int = 64) -> List[np.ndarray]:
    """Up to `count` utterances (audio.wav) of a dataset split, for babble."""
    from .data import split_root
    from .mel import read_wav
    root, split = split_root(split_dir)
    info = json.loads((root / "dataset.json").read_text())
    names = list(info.get("splits", {}).get(split or "train", []))
    if not names:
        raise ValueError(f"{root / 'dataset.json'}: split {split!r} is empty or missing")
    pick = rng.choice(len(names), size=min(count, len(names)), replace=False)
    bank = []
    for k in sorted(pick):
        x, _ = read_wav(root / (split or "train") / names[k] / "audio.wav")
        bank.append(x)
    return bank


def degrade_list(list_path: str, out_dir: str, snr_db: Optional[float] = None,
                 noise: str = "pink", babble_from: Optional[str] = None,
                 rt60: Optional[float] = None, drr_db: float = 5.0, band: Optional[str] = None,
                 level_db: float = 0.0, seed: int = 1, progress: bool = True) -> Dict:
    """Writes DIR/<name>.wav (16 kHz mono s16le) for every recording of the list and
    DIR/list.tsv with the same transcripts; returns a report. Recording k (its line number)
    uses generator [seed, line], so its degradation does not depend on the other lines. A
    copy whose peak would pass full scale is scaled down to 0.99 (`scaled_db`)."""
    from tqdm import tqdm
    from .mel import write_wav
    lp, out = Path(list_path), Path(out_dir)
    items = read_list(lp)
    if noise not in NOISE_KINDS:
        raise ValueError(f"--noise {noise!r}: one of {', '.join(NOISE_KINDS)}")
    if band not in (None, "telephone", "wideband"):
        raise ValueError(f"--band {band!r}: telephone or wideband")
    if rt60 is not None and not (0 < rt60 <= 5):
        raise ValueError(f"--rt60 {rt60}: between 0 and 5 s")
    bank: List[np.ndarray] = []
    if snr_db is not None and noise == "babble":
        if not babble_from:
            raise ValueError("--noise babble needs --babble-from DATASET/SPLIT")
        bank = _babble_bank(babble_from, np.random.default_rng([seed, 0]))
    for no, rec, _ in items:   # every file checked before anything is written
        if not rec.is_file():
            raise ListError(f"{lp}:{no}: {rec}: missing")
    out.mkdir(parents=True, exist_ok=True)
    used, rows, report = set(), [], []
    for no, rec, text in tqdm(items, desc="degrade", disable=not progress, leave=False):
        try:
            x = read_recording(rec)
        except ValueError as e:
            raise ListError(f"{lp}:{no}: {e}") from e
        plan = WavePlan(seed=int(np.random.default_rng([seed, no]).integers(0, 2**63 - 1)),
                        rt60=rt60, drr_db=drr_db, band=band, level_db=level_db,
                        noise=noise if snr_db is not None else None,
                        snr_db=snr_db or 0.0, talkers=4)
        pre = plan.preroll()
        y = apply_plan(plan, np.concatenate([np.zeros(pre, np.float32), x,
                                             np.zeros(POSTROLL, np.float32)]),
                       bank, active_power(x))[pre: pre + x.shape[0]]
        peak = float(np.max(np.abs(y))) if y.size else 0.0
        scaled = 0.0
        if peak > 0.99:
            scaled = 20 * math.log10(0.99 / peak)
            y = gain(y, scaled)
        name = rec.stem
        k = 1
        while name in used:
            k += 1
            name = f"{rec.stem}_{k}"
        used.add(name)
        write_wav(out / f"{name}.wav", y, SR)
        rows.append(f"{name}.wav\t{text}")
        report.append({"line": no, "in": str(rec), "out": str(out / f"{name}.wav"),
                       "seconds": round(y.shape[0] / SR, 3), "scaled_db": round(scaled, 2)})
    (out / "list.tsv").write_text(
        "# degraded by training.augment: " + json.dumps(
            {"snr_db": snr_db, "noise": noise if snr_db is not None else None,
             "rt60": rt60, "drr_db": drr_db if rt60 else None, "band": band,
             "level_db": level_db, "seed": seed}) + "\n" + "\n".join(rows) + "\n")
    return {"list": str(out / "list.tsv"), "count": len(rows),
            "settings": {"snr_db": snr_db, "noise": noise, "babble_from": babble_from,
                         "rt60": rt60, "drr_db": drr_db, "band": band, "level_db": level_db,
                         "seed": seed},
            "recordings": report}


BENCH_EFFECTS = {
    # name: cfg.train overrides on top of "every probability 0, never clean"
    "noise white": {"aug_p_noise": 1.0, "aug_noise_mix": [1, 0, 0]},
    "noise pink": {"aug_p_noise": 1.0, "aug_noise_mix": [0, 1, 0]},
    "noise babble": {"aug_p_noise": 1.0, "aug_noise_mix": [0, 0, 1]},
    "reverb": {"aug_p_reverb": 1.0},
    "telephone": {"aug_p_telephone": 1.0},
    "wideband": {"aug_p_wideband": 1.0},
    "eq (tilt or peak)": {"aug_p_eq": 1.0},
    "clip": {"aug_p_clip": 1.0},
    "level": {"aug_p_level": 1.0},
    "speed": {"aug_p_speed": 1.0},
}
_ALL_P = ("aug_p_clean", "aug_p_noise", "aug_p_reverb", "aug_p_telephone", "aug_p_wideband",
          "aug_p_eq", "aug_p_clip", "aug_p_level", "aug_p_speed")


def bench(data: str, config: str = "tiny", batches: int = 30, batch: int = 4,
          step: bool = False, facekit: Optional[str] = None, progress: bool = True) -> Dict:
    """ms per SegmentSampler.batch(batch) of the train split `data` in each setting (the
    mel warp and gain of the config stay on in every setting, as in training), wall and
    process CPU time (with one torch thread the CPU time is what a busy shared machine
    distorts least); with `step` also a whole step-1 iteration (batch, forward, backward,
    Adam) of the config without and with the default augmentation."""
    import copy
    import torch
    from .config import get_config
    from .data import Dataset, SegmentSampler
    cfg = get_config(config)
    ds = Dataset(data, None, cfg, facekit=facekit, keep_audio=True, progress=progress)
    settings = {"off (aug_wave false)": dict(aug_wave=False),
                "defaults": {}}
    none = {k: 0.0 for k in _ALL_P}
    for name, o in BENCH_EFFECTS.items():
        settings[name] = dict(none, **o)
    settings["all, every probability 1"] = dict({k: 1.0 for k in _ALL_P}, aug_p_clean=0.0,
                                                aug_p_telephone=0.5, aug_p_wideband=0.5)
    res: Dict[str, Dict] = {}
    cfgs = {}
    for name, o in settings.items():
        c = copy.deepcopy(cfg)
        for k, v in o.items():
            setattr(c.train, k, v)
        cfgs[name] = c
        s = SegmentSampler(ds, c, 1, augment=True)
        for _ in range(2):
            s.batch(batch)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(batches):
            s.batch(batch)
        res[name] = {"ms_per_batch": round((time.perf_counter() - t0) / batches * 1000, 2),
                     "cpu_ms_per_batch": round((time.process_time() - c0) / batches * 1000, 2)}
    out = {"data": str(data), "config": config, "batch": batch, "batches": batches,
           "threads": torch.get_num_threads(), "sampler": res}
    if step:
        # Both settings train side by side, in alternating blocks of 5 iterations, so a
        # change in the machine's load (shared here) hits both alike.
        from .model import MeshTalk
        from .losses import Step1Loss
        from .loop import param_groups
        from .data import vertex_stats
        names = ("off (aug_wave false)", "defaults")
        runs = {}
        mean, std = vertex_stats(ds, cfg.train.stats_frames, 1)
        emean, estd = vertex_stats(ds, cfg.train.stats_frames, 1, displacement=True)
        for name in names:
            c = cfgs[name]
            torch.manual_seed(0)
            model = MeshTalk(c)
            model.vertex_mean.copy_(mean)
            model.vertex_std.copy_(std)
            model.expr_mean.copy_(emean)
            model.expr_std.copy_(estd)
            loss_mod = Step1Loss(model, ds.masks, c)
            runs[name] = (loss_mod, torch.optim.Adam(param_groups(loss_mod, c), lr=c.train.lr),
                          SegmentSampler(ds, c, 1, augment=True))

        def one(name):
            loss_mod, opt, s = runs[name]
            b = s.batch(batch)
            loss, _ = loss_mod(b["mel"], b["mel_end"], b["meshes"], b["template"])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        for name in names:
            for _ in range(2):
                one(name)
        rounds = max(2, batches // 5)
        spent = {name: 0.0 for name in names}
        cpu = {name: 0.0 for name in names}
        for _ in range(rounds):
            for name in names:
                t0, c0 = time.perf_counter(), time.process_time()
                for _ in range(5):
                    one(name)
                spent[name] += time.perf_counter() - t0
                cpu[name] += time.process_time() - c0
        steps = {name: {"s_per_iteration": round(spent[name] / (5 * rounds), 4),
                        "cpu_s_per_iteration": round(cpu[name] / (5 * rounds), 4),
                        "iterations": 5 * rounds} for name in names}
        off = "off (aug_wave false)"
        steps["ratio"] = round(spent["defaults"] / spent[off], 3)
        steps["cpu_ratio"] = round(cpu["defaults"] / cpu[off], 3)
        out["step1"] = steps
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python3 -m training.augment", description=(
        "Degraded copies of a list of recordings (noise, reverberation, band limit, level) "
        "for evaluation, or --bench: the cost of the training-time waveform augmentation."))
    p.add_argument("--list", help="recording<TAB>transcript lines (.wav or 16 kHz s16le .raw)")
    p.add_argument("--out", help="folder for the degraded WAVs and list.tsv")
    p.add_argument("--snr", type=float, help="add noise at this SNR (dB, against the active "
                   "speech level)")
    p.add_argument("--noise", default="pink", choices=NOISE_KINDS)
    p.add_argument("--babble-from", help="DATASET/SPLIT whose utterances make the babble")
    p.add_argument("--rt60", type=float, help="reverberation time (s) of a synthetic room")
    p.add_argument("--drr", type=float, default=5.0,
                   help="direct-to-reverberant ratio (dB) with --rt60 (default 5)")
    p.add_argument("--band", choices=("telephone", "wideband"))
    p.add_argument("--level-db", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--bench", metavar="DATASET/SPLIT")
    p.add_argument("--config", default="tiny")
    p.add_argument("--batches", type=int, default=30)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--step", action="store_true", help="with --bench: also time a step-1 "
                   "iteration without and with the default augmentation")
    p.add_argument("--threads", type=int, default=1, help="torch threads for --bench")
    p.add_argument("--facekit")
    a = p.parse_args(argv)
    from .data import DatasetError
    try:
        if a.bench:
            from .env import keep_freed_memory, set_threads
            set_threads(a.threads)
            keep_freed_memory()   # as training does on CPU
            r = bench(a.bench, a.config, a.batches, a.batch, a.step, a.facekit,
                      not a.no_progress)
        else:
            if not a.list or not a.out:
                p.error("--list and --out are required (or --bench DATASET/SPLIT)")
            r = degrade_list(a.list, a.out, a.snr, a.noise, a.babble_from, a.rt60, a.drr,
                             a.band, a.level_db, a.seed, not a.no_progress)
    except (ListError, DatasetError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if a.json:
        print(json.dumps(r, indent=1))
    elif a.bench:
        for k, v in r["sampler"].items():
            print(f"{k:28s} {v['ms_per_batch']:8.2f} ms / batch({r['batch']}) "
                  f"(CPU {v['cpu_ms_per_batch']:.2f} ms)")
        for k, v in r.get("step1", {}).items():
            print(f"step-1 iteration {k}: {v}")
    else:
        print(f"{r['count']} recordings -> {r['list']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
