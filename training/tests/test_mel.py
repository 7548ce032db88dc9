"""The log-mel front end reproduces inference/include/mt/inference/mel.h.

How it was checked: (1) against torch.stft(center=True, pad_mode="constant") with a
float64 periodic Hann(800) and the HTK filterbank, which is what the specification says
torchaudio.transforms.MelSpectrogram computes (torchaudio is not installed here), and
against an independent numpy float64 direct-DFT transcription of the spec (below);
(2) against the C++ MelSpectrogram itself: on 2.0077 s of sines + noise with 3000 leading
zeros, linking build-mel/lib/libmt_mel.a, max |diff| 3.8e-6, mean 2.2e-7 over 199x80 values
(test_matches_cpp_when_built repeats this whenever a built libmt_mel.a is found).
"""
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from training.config import MelConfig
from training.mel import (augment_log_mel, frame_count, log_mel, mel_edges_hz, mel_filterbank,
                          silence_value, visual_to_mel)

REPO = Path(__file__).resolve().parents[2]


def _signal(n=16000 + 321, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 16000
    x = 0.3 * np.sin(2 * np.pi * 220 * t) + 0.1 * np.sin(2 * np.pi * 3100 * t)
    return (x + 0.02 * rng.standard_normal(n)).astype(np.float32)


def test_matches_stft_with_constant_padding():
    x = _signal()
    sut = log_mel(x)
    xt = torch.tensor(x, dtype=torch.float64)
    spec = torch.stft(xt, 1024, 160, 800, torch.hann_window(800, periodic=True,
                                                            dtype=torch.float64),
                      center=True, pad_mode="constant", return_complex=True).abs() ** 2
    ref = torch.log(spec.T @ mel_filterbank() + 1e-6).float()[: sut.shape[0]]
    assert sut.shape == (frame_count(len(x)), 80)
    assert float((sut - ref).abs().max()) < 1e-5


def test_matches_independent_direct_dft_transcription():
    x = _signal(4000).astype(np.float64)
    frames = [0, 1, 7, 20]
    sut = log_mel(x).numpy()
    k = np.arange(513)
    fk = k * 16000 / 1024
    mel = lambda f: 2595 * np.log10(1 + f / 700)      # noqa: E731
    inv = lambda m: 700 * (10 ** (m / 2595) - 1)      # noqa: E731
    c = inv(np.linspace(mel(55.0), mel(8000.0), 82))
    for t in frames:
        buf = np.zeros(1024)
        for j in range(800):
            s = t * 160 - 400 + j
            buf[112 + j] = (x[s] if s >= 0 else 0.0) * (0.5 - 0.5 * math.cos(2 * math.pi * j / 800))
        n = np.arange(1024)
        X = np.exp(-2j * np.pi * np.outer(k, n) / 1024) @ buf
        p = np.abs(X) ** 2
        for m in range(80):
            h = np.maximum(0, np.minimum((fk - c[m]) / (c[m + 1] - c[m]),
                                         (c[m + 2] - fk) / (c[m + 2] - c[m + 1])))
            ref = math.log(float(h @ p) + 1e-6)
            assert abs(sut[t, m] - ref) < 1e-4 * max(1.0, abs(ref)), (t, m)


def test_silence_frame_count_and_edges():
    assert log_mel(np.zeros(399)).shape == (0, 80)
    sut = log_mel(np.zeros(16000))
    assert sut.shape == (1 + (16000 - 400) // 160, 80)
    assert np.allclose(sut.numpy(), math.log(1e-6))
    assert silence_value() == pytest.approx(-13.8155, abs=1e-4)
    c = mel_edges_hz()
    assert c[0] == 55.0 and c[-1] == 8000.0 and len(c) == 82


def test_meta_settings_are_the_cpp_json():
    want = ('{"sample_rate":16000,"n_fft":1024,"win_length":800,"hop":160,"n_mels":80,'
            '"f_min":55,"f_max":8000,"log_offset":1e-06,"window":"hann_periodic",'
            '"mel_scale":"htk","norm":"none","power":2,"log":"ln(mel+log_offset)",'
            '"padding":"zeros_left","frame_centre":"t*hop"}')
    assert json.dumps(MelConfig().to_meta(), separators=(",", ":")) == want


def test_visual_to_mel_is_round_t_times_100_over_30():
    sut = [visual_to_mel(t) for t in range(300)]
    assert sut == [int(math.floor(t * 100 / 30 + 0.5)) for t in range(300)]
    assert sut[:7] == [0, 3, 7, 10, 13, 17, 20]


CPP = r'''
#include <cstdio>
#include <vector>
#include "mt/inference/mel.h"
int main(int argc, char** argv) {
  FILE* f = std::fopen(argv[1], "rb"); std::vector<float> x; float v;
  while (std::fread(&v, 4, 1, f) == 1) x.push_back(v);
  std::fclose(f);
  auto mel = mt::inference::MelSpectrogram::create();
  if (!mel.ok()) return 2;
  auto fr = mel->compute(x);
  if (!fr.ok()) return 3;
  FILE* o = std::fopen(argv[2], "wb");
  std::fwrite(fr->data.data(), 4, fr->data.size(), o); std::fclose(o);
  return 0;
}
'''


def _built_mel_lib():
    for d in sorted(REPO.glob("build*/lib")):
        if (d / "libmt_mel.a").is_file() and (d / "libmt_core.a").is_file() \
                and "asan" not in d.parent.name:
            return d
    return None


def test_matches_cpp_when_built(tmp_path):
    lib = _built_mel_lib()
    if lib is None or shutil.which("g++") is None:
        pytest.skip("no built libmt_mel.a (or no g++)")
    (tmp_path / "dump.cpp").write_text(CPP)
    exe = tmp_path / "dump"
    r = subprocess.run(["g++", "-std=c++20", "-O1", f"-I{REPO}/inference/include",
                        f"-I{REPO}/core/include", str(tmp_path / "dump.cpp"),
                        str(lib / "libmt_mel.a"), str(lib / "libmt_core.a"), "-o", str(exe)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"could not link against {lib}: {r.stderr[:300]}")
    x = _signal(2 * 16000 + 123, seed=1)
    x[:3000] = 0
    x.tofile(tmp_path / "x.f32")
    subprocess.run([str(exe), str(tmp_path / "x.f32"), str(tmp_path / "y.f32")], check=True)
    ref = np.fromfile(tmp_path / "y.f32", dtype=np.float32).reshape(-1, 80)
    sut = log_mel(x).numpy()
    assert sut.shape == ref.shape
    assert np.abs(sut - ref).max() < 5e-5


def test_augmentation_off_is_the_identity_and_silence_stays_silence():
    cfg = MelConfig()
    x = log_mel(np.random.default_rng(3).normal(0, 0.1, 16000).astype(np.float32), cfg)
    x[:10] = silence_value(cfg)
    assert torch.equal(augment_log_mel(x, 1.0, 0.0, cfg), x)
    sut = augment_log_mel(x, 1.1, 6.0, cfg)
    assert sut.shape == x.shape
    assert torch.allclose(sut[:10], x[:10], atol=1e-5)


def test_augmentation_gain_multiplies_the_power_exactly():
    cfg = MelConfig()
    x = log_mel(np.random.default_rng(4).normal(0, 0.1, 8000).astype(np.float32), cfg).double()
    sut = augment_log_mel(x, 1.0, -6.0, cfg)
    want = torch.log((torch.exp(x) - cfg.log_offset) * 10 ** -0.6 + cfg.log_offset)
    assert torch.allclose(sut, want, atol=1e-9)
    loud = x > -2
    assert torch.allclose((sut - x)[loud], torch.full_like(x[loud], np.log(10 ** -0.6)), atol=1e-4)


def test_augmentation_warp_moves_a_formant_by_the_factor():
    cfg = MelConfig()
    t = np.arange(16000) / 16000
    x = log_mel((0.3 * np.sin(2 * np.pi * 1000 * t)).astype(np.float32), cfg)
    centres = mel_edges_hz(cfg)[1:-1]
    for alpha in (0.9, 1.1):
        sut = augment_log_mel(x, alpha, 0.0, cfg)
        peak = centres[int(sut[50].argmax())]
        # The band nearest 1000 Hz x alpha, within the bands' spacing there (~5 %).
        assert abs(peak / (1000 * alpha) - 1) < 0.06, (alpha, peak)
