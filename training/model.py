"""MeshTalk (Richard et al., ICCV 2021) and the regression baseline, assembled from the
blocks of training.networks on the shared exported surface of training.streaming, and the
Gumbel helpers of training (straight-through estimator) and evaluation (the C++ runtime's
counter-based noise)."""
from __future__ import annotations

from typing import List, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import Config
from .networks import AudioEncoder, ContextModel, Decoder, ExpressionEncoder, Fusion, lrelu
from .streaming import StreamingFace


class MeshTalk(StreamingFace):
    """The whole model. Batched building blocks for training; exported single-stream methods
    (no batch dimension) for the device, see training/README.md."""

    def __init__(self, cfg: Config):
        super().__init__(cfg)
        m = cfg.model
        self.heads, self.classes = m.heads, m.classes
        self.audio_code_size = m.audio_code
        self.lookahead_frames = m.lookahead_ms * cfg.mel.sample_rate // (1000 * cfg.mel.hop)
        self.audio = AudioEncoder(cfg)
        self.expr = ExpressionEncoder(cfg)
        self.fusion = Fusion(cfg)
        self.decoder = Decoder(cfg, m.heads * m.classes, displacement=True)
        self.context = ContextModel(cfg)
        # Expression-encoder input normalisation: per-vertex mean/std of the displacement
        # (mesh - the person's template) over the training data. Normalising whole meshes
        # (vertex_mean/std) lets identity dominate the input: on the narrow face the
        # identity spread is ~7x the expression spread on the upper face, and the encoder's
        # code stayed constant over time (the categorical latent then carried nothing).
        self.register_buffer("expr_mean", torch.zeros(m.vertex_count, 3))
        self.register_buffer("expr_std", torch.ones(m.vertex_count, 3))

    # -- helpers (batched) ----------------------------------------------------------------
    def expr_input(self, meshes: Tensor, template: Tensor) -> Tensor:
        """meshes [..., T, V, 3], template [..., V, 3] -> normalised displacement
        [..., T, V*3] (the expression encoder's input)."""
        d = meshes - template.unsqueeze(-3)
        return ((d - self.expr_mean) / self.expr_std).flatten(-2)

    def to_mesh(self, out: Tensor, template: Tensor) -> Tensor:
        """Decoder output (normalised displacement) [..., T, V*3] and template [..., V, 3]
        (mm) -> meshes [..., T, V, 3] = template + out * expr_std + expr_mean (mm)."""
        d = out.view(out.shape[:-1] + (self.vertex_count, 3))
        return template.unsqueeze(-3) + d * self.expr_std + self.expr_mean

    def one_hot(self, codes: Tensor) -> Tensor:
        return F.one_hot(codes, self.classes).to(torch.float32).flatten(-2)

    def decode_batch(self, onehot: Tensor, template: Tensor) -> Tensor:
        """onehot [B, T, H*C], template [B, V, 3] -> meshes [B, T, V, 3]."""
        tcode = self.decoder.encode_template(self.normalise(template))
        out, _ = self.decoder(onehot, tcode, self.decoder.zero_state(onehot))
        return self.to_mesh(out, template)

    # -- exported whole-sequence path ----------------------------------------------------
    @torch.jit.export
    def audio_codes(self, mel: Tensor, frames: int) -> Tensor:
        """mel [M, n_mels] log-mel of the whole utterance -> audio codes [frames, A]."""
        p = self.pad_mel(mel, frames).unsqueeze(0)
        return self.audio.codes(p, self.mel_ends(frames).unsqueeze(0))[0]

    @torch.jit.export
    def encode(self, meshes: Tensor, audio_codes: Tensor, template: Tensor) -> Tensor:
        """Re-targeting / dubbing: meshes [T, V, 3] of a person whose neutral face is
        template [V, 3] (mm), audio codes [T, A] -> codes [T, H] (argmax of the fused
        categorical). Decode with another template to re-target."""
        ex = self.expr(self.expr_input(meshes, template).unsqueeze(0))
        return self.fusion(ex, audio_codes.unsqueeze(0))[0].argmax(-1)

    @torch.jit.export
    def context_logits(self, codes: Tensor, audio_codes: Tensor) -> Tensor:
        """Teacher-forced context-model logits: codes [T, H], audio codes [T, A] -> [T, H, C]."""
        return self.context(codes.unsqueeze(0), audio_codes.unsqueeze(0))[0]

    @torch.jit.export
    def sample(self, audio_codes: Tensor, gumbel: Tensor) -> Tensor:
        """Autoregressive sampling: audio codes [T, A], Gumbel noise [T, H, C] (zeros for
        argmax) -> codes [T, H]. Frame by frame with context_step."""
        state = self.context_initial_state()
        out: List[Tensor] = []
        for t in range(audio_codes.shape[0]):
            c, _, state = self.context.step(audio_codes[t], gumbel[t], state)
            out.append(c)
        return torch.stack(out, 0) if len(out) > 0 else torch.zeros(0, self.heads, dtype=torch.long)

    @torch.jit.export
    def decode(self, codes: Tensor, template: Tensor) -> Tensor:
        """codes [T, H], template [V, 3] (mm) -> meshes [T, V, 3] (mm)."""
        return self.decode_batch(self.one_hot(codes).unsqueeze(0), template.unsqueeze(0))[0]

    def forward(self, mel: Tensor, template: Tensor, gumbel: Tensor) -> Tensor:
        """Audio-driven animation: mel [M, n_mels], template [V, 3], gumbel [T, H, C]
        -> meshes [T, V, 3]; T = gumbel.shape[0]."""
        codes = self.sample(self.audio_codes(mel, gumbel.shape[0]), gumbel)
        return self.decode(codes, template)

    @torch.jit.export
    def animate(self, mel: Tensor, template: Tensor, gumbel: Tensor) -> Tensor:
        return self.forward(mel, template, gumbel)

    @torch.jit.export
    def audio_window_code(self, window: Tensor) -> Tensor:
        """One visual frame's audio code from its whole mel window [window_frames, n_mels]
        (mel frames j(t) - context .. j(t) + look-ahead), computed from scratch: the way the
        original release runs the encoder. Only the benchmark's reference uses it; the device
        streams with audio_push."""
        end = torch.full((1, 1), window.shape[0] - 1, dtype=torch.long)
        return self.audio.codes(window.unsqueeze(0), end)[0, 0]

    # -- exported streaming path (audio and template: StreamingFace) ---------------------
    @torch.jit.export
    def context_initial_state(self) -> Tensor:
        return torch.zeros(self.context.state_size)

    @torch.jit.export
    def context_step(self, audio_code: Tensor, gumbel: Tensor, state: Tensor
                     ) -> Tuple[Tensor, Tensor, Tensor]:
        """audio code [A], gumbel [H, C] -> (codes [H] long, logits [H, C], new state)."""
        return self.context.step(audio_code, gumbel, state)

    @torch.jit.export
    def context_bases(self, audio_code: Tensor, state: Tensor) -> Tuple[Tensor, Tensor]:
        """audio code [A], state -> (bases [layers, H, D], oa [H, C]): the part of context_step
        that does not depend on this frame's codes (ContextModel.step_bases)."""
        return self.context.step_bases(audio_code, state)

    @torch.jit.export
    def decode_step(self, codes: Tensor, template_code: Tensor, state: Tensor
                    ) -> Tuple[Tensor, Tensor]:
        """codes [H] long, template code, state [2, layers, n] -> (mesh [V, 3] mm, state)."""
        out, state = self.decode_frame(self.one_hot(codes), template_code, state)
        template = self.denormalise(template_code[: self.vertex_count * 3])
        return self.to_mesh(out.unsqueeze(0), template)[0], state


class RegressionBaseline(StreamingFace):
    """VOCA-like baseline: the same audio encoder and decoder with a continuous code from
    the audio alone, no categorical latent, no sampling."""

    def __init__(self, cfg: Config):
        super().__init__(cfg)
        m = cfg.model
        self.slope = m.leaky
        self.audio = AudioEncoder(cfg)
        self.to_code = nn.Linear(m.audio_code, m.reg_code)
        self.decoder = Decoder(cfg, m.reg_code)

    def run_batch(self, mel: Tensor, ends: Tensor, template: Tensor) -> Tensor:
        code = lrelu(self.to_code(self.audio.codes(mel, ends)), self.slope)
        tcode = self.decoder.encode_template(self.normalise(template))
        out, _ = self.decoder(code, tcode, self.decoder.zero_state(mel))
        return self.denormalise(out)

    def forward(self, mel: Tensor, template: Tensor, frames: int) -> Tensor:
        """mel [M, n_mels], template [V, 3] -> meshes [frames, V, 3]."""
        p = self.pad_mel(mel, frames).unsqueeze(0)
        return self.run_batch(p, self.mel_ends(frames).unsqueeze(0), template.unsqueeze(0))[0]

    @torch.jit.export
    def animate(self, mel: Tensor, template: Tensor, frames: int) -> Tensor:
        return self.forward(mel, template, frames)

    @torch.jit.export
    def decode_step(self, audio_code: Tensor, template_code: Tensor, state: Tensor
                    ) -> Tuple[Tensor, Tensor]:
        """audio code [A] (from audio_push) -> (mesh [V, 3], state)."""
        code = lrelu(self.to_code(audio_code.unsqueeze(0)), self.slope)[0]
        out, state = self.decode_frame(code, template_code, state)
        return self.denormalise(out), state


def gumbel_softmax_st(logp: Tensor, tau: float, hard_only: bool, noise: float = 1.0) -> Tensor:
    """Straight-through Gumbel-softmax over the last axis (hard one-hot forward, soft
    gradient); hard_only: plain argmax one-hot (evaluation). `noise` scales the Gumbel
    noise (1: the standard estimator; the forward code is argmax(logp + noise * g), so tau
    only shapes the backward pass)."""
    if hard_only:
        return F.one_hot(logp.argmax(-1), logp.shape[-1]).to(logp.dtype)
    g = -torch.log(-torch.log(torch.rand_like(logp).clamp(1e-10, 1.0 - 1e-7)))
    soft = F.softmax((logp + noise * g) / tau, -1)
    hard = F.one_hot(soft.argmax(-1), logp.shape[-1]).to(logp.dtype)
    return hard - soft.detach() + soft


def _splitmix64(z):
    """splitmix64 over a numpy uint64 array (wrapping arithmetic)."""
    z = z + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def gumbel_noise(shape, seed: int) -> Tensor:
    """Gumbel(0, 1) noise [T, H, C] from a seed, counter-based: the transcription of the C++
    runtime's inference/include/mt/inference/gumbel.h, so that the Python evaluation and the
    device sample with the same numbers. Element (t, h, c) uses counter (t*H + h)*C + c:
    k = splitmix64(seed), x = splitmix64(k + counter), u = ((x >> 11) + 0.5) * 2^-53,
    g = -ln(-ln u) in float64, rounded to float32."""
    t, h, c = (int(x) for x in shape)
    with np.errstate(over="ignore"):
        key = _splitmix64(np.array([int(seed) & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64))[0]
        idx = np.arange(t * h * c, dtype=np.uint64)
        x = _splitmix64(idx + key)
    u = ((x >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53
    g = -np.log(-np.log(u))
    return torch.from_numpy(g.astype(np.float32).reshape(t, h, c))
