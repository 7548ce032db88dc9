"""Configurations: every model size and training setting is a value here.

`get_config("tiny")` trains in well under two minutes on two cores (tests and the C++ tests
use it); `get_config("default")` is the narrow-face model of MESHTALK.md (V=6706, H=16,
C=128). Values can be overridden with `apply_overrides(cfg, ["model.heads=8", ...])`.
"""
from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, Dict, List


@dataclass
class MelConfig:
    """The log-mel settings; exactly the C++ MelSettings (mel.h). Not meant to be changed."""
    sample_rate: int = 16000
    n_fft: int = 1024
    win_length: int = 800
    hop: int = 160
    n_mels: int = 80
    f_min: float = 55.0
    f_max: float = 8000.0
    log_offset: float = 1e-6

    def to_meta(self) -> Dict[str, Any]:
        """The same keys and values as C++ MelSettings::to_json()."""
        return {
            "sample_rate": self.sample_rate, "n_fft": self.n_fft,
            "win_length": self.win_length, "hop": self.hop, "n_mels": self.n_mels,
            "f_min": _num(self.f_min), "f_max": _num(self.f_max),
            "log_offset": self.log_offset, "window": "hann_periodic", "mel_scale": "htk",
            "norm": "none", "power": 2, "log": "ln(mel+log_offset)",
            "padding": "zeros_left", "frame_centre": "t*hop",
        }


def _num(x: float):
    return int(x) if float(x).is_integer() else x


@dataclass
class ModelConfig:
    vertex_count: int = 6706          # V; must equal the dataset's vertex_count
    heads: int = 16                   # H categorical heads
    classes: int = 128                # C classes per head
    fps: int = 30
    # Audio encoder (MESHTALK.md "Audio encoder"; streaming causal temporal CNN).
    context_ms: int = 500             # mel history before the frame
    lookahead_ms: int = 100           # mel frames after the frame (the only look-ahead)
    audio_channels: int = 128
    audio_first_taps: int = 5
    audio_taps: int = 5
    audio_dilations: List[int] = field(default_factory=lambda: [1, 2, 3, 1, 2, 3])
    audio_code: int = 128
    # Expression encoder: V*3 -> hidden... -> LSTM -> code.
    expr_hidden: List[int] = field(default_factory=lambda: [256, 128, 128])
    expr_lstm: int = 128
    expr_code: int = 128
    # Fusion MLP [expr code, audio code] -> H*C logits.
    fusion_hidden: List[int] = field(default_factory=lambda: [256, 256])
    # UNet decoder.
    dec_hidden: List[int] = field(default_factory=lambda: [512, 256, 128])
    dec_lstm_layers: int = 2
    # Context model (paper §3.2): hidden per head, kernel 2, dilations.
    ctx_hidden: int = 64
    ctx_dilations: List[int] = field(default_factory=lambda: [1, 2, 4, 8])
    # Regression baseline: continuous code size.
    reg_code: int = 128
    leaky: float = 0.2


@dataclass
class TrainConfig:
    seed: int = 1
    batch: int = 8
    segment: int = 32                 # visual frames per training segment
    lr: float = 1e-3
    weight_decay: float = 0.0
    step1_iters: int = 6000
    step2_iters: int = 4000
    baseline_iters: int = 6000
    lr_drop_at: float = 0.8           # lr x0.1 after this fraction of the iterations
    warmup: int = 200                 # linear lr warm-up iterations (Adam's first steps move
                                      # every output weight by ~lr: warm-up avoids a spike)
    grad_clip: float = 0.0            # steps 1 and 2: clip the gradient's global norm to
                                      # this (0: never); gnorm is logged either way
    baseline_grad_clip: float = 1.0   # the same for the regression baseline, which diverged
                                      # without it at the default size (iteration 3,400: loss
                                      # 1.5 -> 2,000, never back under 5). Adam is blind to a
                                      # constant gradient scale, so clipping below the usual
                                      # norm (10-20) only caps the spikes
    gumbel_tau: float = 1.0
    lr_wide: float = 0.05             # lr factor for layers with V*3 inputs (template and
                                      # expression encoders' first layers): Adam moves each of
                                      # their ~20k input weights by ~lr per step, so their
                                      # outputs change ~V*3 times faster than other layers'
    gumbel_noise: float = 1.0         # scale of the Gumbel noise in step-1 training
    gumbel_anneal: float = 0.5        # noise ramps 0 -> gumbel_noise over this fraction of
                                      # the step-1 iterations
    region_low: float = 0.1           # weight outside a region in the region losses
    upper_low: float = 0.02           # the same for the upper-face loss: the mouth's motion
                                      # variance is ~15x the upper face's, so at 0.1 the
                                      # mouth outside the mask still made ~70 % of it
    region_norm: bool = True          # scale each region term by (rec baseline / its own
                                      # static-mean baseline) so that every region counts as
                                      # much as the whole-face reconstruction, see
                                      # losses.Step1Loss
    w_xmod: float = 1.0
    w_eyelid: float = 1.0
    w_recon: float = 1.0
    w_usage: float = 1.0              # code-usage (diversity) term, see losses.Step1Loss
    aug_warp: float = 0.1             # training audio: vocal tract length factor drawn from
                                      # U[1 - aug_warp, 1 + aug_warp] per segment
                                      # (mel.augment_log_mel; 0: off); the test voices'
                                      # speakers are unseen, and 16 voices were too few
    aug_gain_db: float = 6.0          # and a level change drawn from U[-6, 6] dB (0: off)
    # Waveform augmentation (augment.py; data.SegmentSampler, and step 2's ctx_aug_variants
    # without speed): per training segment the audio window is degraded as a headset
    # microphone in a room would, then its log-mel computed (the mel warp and gain above
    # compose on top). Each effect fires with its probability; ranges are [low, high]
    # uniform unless said. Validation, evaluation and step 2's clean codes never see it.
    aug_wave: bool = True             # the one switch: false gives exactly the batches of
                                      # the mel-only augmentation (no value is drawn)
    aug_p_clean: float = 0.2          # a segment gets no waveform effect at all (so training
                                      # keeps seeing clean audio); else each effect below
    aug_p_noise: float = 0.5          # additive noise ...
    aug_snr_db: List[float] = field(default_factory=lambda: [5.0, 40.0])
                                      # ... at this SNR against the utterance's active level
    aug_noise_mix: List[float] = field(default_factory=lambda: [1.0, 1.0, 2.0])
                                      # relative odds of white, pink, babble
    aug_babble_talkers: List[int] = field(default_factory=lambda: [3, 6])
                                      # babble: this many other training utterances summed
                                      # (other people's when there are), random offsets
    aug_p_reverb: float = 0.4         # a synthetic room (augment.reverb_ir) ...
    aug_rt60: List[float] = field(default_factory=lambda: [0.1, 0.8])   # ... RT60 s
    aug_drr_db: List[float] = field(default_factory=lambda: [0.0, 15.0])
                                      # ... direct-to-reverberant ratio (a headset's mouth is
                                      # near: mostly direct sound)
    aug_p_telephone: float = 0.1      # band 300-3400 Hz (ITU-T G.712); exclusive with ...
    aug_p_wideband: float = 0.2       # ... a wide-band channel (Bluetooth mSBC, G.722):
    aug_wideband_hz: List[float] = field(default_factory=lambda: [7000.0, 7800.0])
                                      # low pass ending here, high pass at 50 Hz
    aug_p_eq: float = 0.4             # microphone colour: half the time a spectral tilt ...
    aug_tilt_db_oct: float = 3.0      # ... of U[-3, 3] dB/octave around 1 kHz, else a peak
    aug_peak_db: float = 8.0          # or dip of U[-8, 8] dB (RBJ peaking EQ) ...
    aug_peak_hz: List[float] = field(default_factory=lambda: [200.0, 5000.0])
                                      # ... centred log-uniformly in this range ...
    aug_peak_q: List[float] = field(default_factory=lambda: [0.7, 2.5])   # ... with this Q
    aug_p_clip: float = 0.1           # clipping at U[1, 6] dB below the segment's peak
    aug_clip_db: List[float] = field(default_factory=lambda: [1.0, 6.0])
    aug_p_level: float = 0.5          # a level change of U[-12, 12] dB
    aug_level_db: float = 12.0
    aug_p_speed: float = 0.3          # speed perturbation (resampling: tempo and pitch) by
    aug_speed: List[float] = field(default_factory=lambda: [0.9, 1.1])
                                      # a factor in this range; the target meshes are
                                      # resampled to match (data.SegmentSampler)
    val_every: int = 500
    ckpt_every: int = 500
    val_batches: int = 8
    stats_frames: int = 20000         # frames used for the per-vertex mean/std
    ctx_segment: int = 96             # step 2: frames per teacher-forced crop
    ctx_aug_variants: int = 0         # step 2: audio codes of this many augmented copies of
                                      # each training sequence's audio (aug_warp, aug_gain_db)
                                      # beside the clean one; a crop takes the clean audio 1
                                      # time in K + 1, else a copy; the codes to predict stay
                                      # the clean audio's
    ctx_code_noise: float = 0.0       # step 2: this fraction of the context model's input codes
                                      # replaced by uniformly drawn classes (targets unchanged)
    ctx_keep_best: bool = False       # step 2: the finished model is the context model of the
                                      # lowest validation cross-entropy, not the last one
    threads: int = 0                  # 0: all cores


@dataclass
class Config:
    name: str = "default"
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    mel: MelConfig = field(default_factory=MelConfig)

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: Dict[str, Any]) -> "Config":
        return Config(name=d.get("name", "custom"), model=ModelConfig(**d["model"]),
                      train=TrainConfig(**d["train"]), mel=MelConfig(**d.get("mel", {})))


def tiny() -> Config:
    m = ModelConfig(heads=4, classes=16, audio_channels=32, audio_dilations=[1, 2, 4],
                    audio_code=32, expr_hidden=[64, 32], expr_lstm=32, expr_code=32,
                    fusion_hidden=[64], dec_hidden=[64, 32, 32], ctx_hidden=8,
                    ctx_dilations=[1, 2, 4, 8], reg_code=32)
    t = TrainConfig(batch=4, segment=16, lr=2e-3, step1_iters=200, step2_iters=120,
                    baseline_iters=60, val_every=40, ckpt_every=40, val_batches=2,
                    stats_frames=2000, ctx_segment=48, warmup=20)
    return Config(name="tiny", model=m, train=t)


def default() -> Config:
    return Config(name="default")


CONFIGS = {"tiny": tiny, "default": default}


def get_config(name: str) -> Config:
    if name not in CONFIGS:
        raise ValueError(f"unknown config {name!r}; known: {sorted(CONFIGS)}")
    return CONFIGS[name]()


def apply_overrides(cfg: Config, overrides: List[str]) -> Config:
    """`section.key=value` (value parsed as JSON, else taken as a string)."""
    cfg = copy.deepcopy(cfg)
    for item in overrides or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ValueError(f"override {item!r} is not section.key=value")
        key, raw = item.split("=", 1)
        section, name = key.split(".", 1)
        obj = getattr(cfg, section, None)
        if obj is None or not hasattr(obj, name):
            raise ValueError(f"override {item!r}: no setting {key}")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        setattr(obj, name, value)
    return cfg


def mel_frames_per_visual(cfg: Config) -> float:
    return cfg.mel.sample_rate / cfg.mel.hop / cfg.model.fps
