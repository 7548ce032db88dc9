"""The single-stream surface that MeshTalk and the regression baseline share: the methods the
C++ runtime calls on an exported file for the audio encoder and the decoder (the table in
training/README.md, "Exported model file"), the per-vertex normalisation they work in, and the
mapping of visual frames onto mel frames that the whole-sequence paths use.

Contract of the exported methods: one stream, no batch dimension; meshes and templates in mm;
state tensors are opaque float tensors, got from the `*_initial_state` methods and passed back
unchanged; a state belongs to one stream. What the decoder's output means (a mesh or a
displacement) is the subclass's, so `decode_step` is each subclass's own.
"""
from __future__ import annotations

from typing import Tuple

import torch
from torch import Tensor, nn

from .config import Config


class StreamingFace(nn.Module):
    """Base of MeshTalk and RegressionBaseline. A subclass sets `audio` (an AudioEncoder) and
    `decoder` (a Decoder) itself, so that each keeps the order of its parts (the order of its
    state_dict and of its exported file). The C++ runtime reads attributes by name (`audio`,
    `decoder`, `vertex_mean`, `vertex_std`, ...), so they keep theirs."""

    def __init__(self, cfg: Config):
        super().__init__()
        m = cfg.model
        self.vertex_count = m.vertex_count
        self.silence = float(torch.tensor(cfg.mel.log_offset).log())
        self.context_frames = m.context_ms * cfg.mel.sample_rate // (1000 * cfg.mel.hop)
        self.mel_num, self.mel_den = 2 * cfg.mel.sample_rate, 2 * cfg.mel.hop * m.fps
        self.mel_half = cfg.mel.hop * m.fps
        self.register_buffer("vertex_mean", torch.zeros(m.vertex_count, 3))
        self.register_buffer("vertex_std", torch.ones(m.vertex_count, 3))

    # -- helpers (batched) ----------------------------------------------------------------
    def normalise(self, meshes: Tensor) -> Tensor:
        return ((meshes - self.vertex_mean) / self.vertex_std).flatten(-2)

    def denormalise(self, x: Tensor) -> Tensor:
        x = x.view(x.shape[:-1] + (self.vertex_count, 3))
        return x * self.vertex_std + self.vertex_mean

    def mel_ends(self, frames: int) -> Tensor:
        """Index in pad_mel's output of the last mel frame of each visual frame's window."""
        t = torch.arange(frames)
        m = torch.div(t * self.mel_num + self.mel_half, self.mel_den, rounding_mode="floor")
        return m + self.audio.window - 1

    def pad_mel(self, mel: Tensor, frames: int) -> Tensor:
        """mel [M, n_mels] -> [L, n_mels] with context_frames of silence before and enough
        after for `frames` visual frames."""
        ends = self.mel_ends(frames)
        length = int(ends[-1]) + 1 if frames > 0 else 0
        out = torch.full((length, mel.shape[1]), self.silence)
        n = min(mel.shape[0], length - self.context_frames)
        if n > 0:
            out[self.context_frames: self.context_frames + n] = mel[:n]
        return out

    def decode_frame(self, code: Tensor, template_code: Tensor, state: Tensor
                     ) -> Tuple[Tensor, Tensor]:
        """One frame through the decoder: code [code_in], template code, state [2, layers, n]
        -> (decoder output [V*3] in normalised coordinates, new state)."""
        hx = (state[0].unsqueeze(1).contiguous(), state[1].unsqueeze(1).contiguous())
        out, hx = self.decoder(code.view(1, 1, -1), template_code.unsqueeze(0), hx)
        return out[0, 0], torch.stack([hx[0][:, 0], hx[1][:, 0]], 0)

    # -- exported streaming path ---------------------------------------------------------
    @torch.jit.export
    def audio_initial_state(self) -> Tensor:
        return self.audio.initial_state(self.silence)

    @torch.jit.export
    def audio_push(self, mel_frame: Tensor, state: Tensor) -> Tuple[Tensor, Tensor]:
        """One new log-mel frame j [n_mels] -> (audio code [A] of the window ending at j,
        which is visual frame t's code when j == visual_to_mel(t) + lookahead_frames;
        new state)."""
        return self.audio.step(mel_frame, state)

    @torch.jit.export
    def encode_template(self, template: Tensor) -> Tensor:
        """template [V, 3] mm -> template code [V*3 + sum(dec_hidden)] (cache per face)."""
        return self.decoder.encode_template(self.normalise(template).unsqueeze(0))[0]

    @torch.jit.export
    def decoder_initial_state(self) -> Tensor:
        return torch.zeros(2, self.decoder.lstm_layers, self.decoder.lstm_size)
