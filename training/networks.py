"""The building blocks of MeshTalk (Richard et al., ICCV 2021, §3; sizes from
training.config), which training.model assembles into MeshTalk and the regression baseline.
Every layer that holds weights is an nn.Linear or nn.LSTM, so that
torch.quantization.quantize_dynamic reaches all of them (temporal convolutions are Linear
layers over stacked taps); the context model's per-head embedding is the only nn.Embedding.

How each block streams (the exported methods over them: training/README.md, "Exported
model file"):
  * Audio encoder: a causal stack of valid temporal convolutions over log-mel frames; the
    code of visual frame t is Linear(mean of the last K top-layer outputs) at mel frame
    e = visual_to_mel(t) + lookahead_frames, so it depends on exactly mel frames
    e - W + 1 .. e (W = context + lookahead + 1 = 61 by default). Mel frames before 0 and
    after the end are digital silence, ln(1e-6). `step` takes one mel frame.
  * Context model: masked PixelCNN-style network over heads (kernel 2 in time, dilations
    1,2,4,8, paper §3.2) that is causal in time and head order by construction: head h's
    "current step" weights only have inputs for heads < h (first layer) / <= h (later).
  * Decoder: UNet over vertices; the template encoding is computed once per face.

The C++ runtime reads these modules' attributes by name from an exported file
(inference/src/torch_weights.cpp): renaming one breaks it.
"""
from __future__ import annotations

from typing import List, Tuple

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import Config


def lrelu(x: Tensor, slope: float) -> Tensor:
    return F.leaky_relu(x, slope)


class TemporalConv(nn.Module):
    """Causal valid 1-D convolution as a Linear over stacked taps (oldest tap first):
    out[t] = W [x[t - span], x[t - span + d], ..., x[t]] + b, span = (taps - 1) * d."""

    def __init__(self, cin: int, cout: int, taps: int, dilation: int):
        super().__init__()
        self.cin, self.taps, self.dilation = cin, taps, dilation
        self.span = (taps - 1) * dilation
        self.lin = nn.Linear(cin * taps, cout)

    def forward(self, x: Tensor) -> Tensor:
        """x [B, L, cin] -> [B, L - span, cout]."""
        n = x.shape[1] - self.span
        cols = [x[:, i * self.dilation: i * self.dilation + n] for i in range(self.taps)]
        return self.lin(torch.cat(cols, -1))

    def step(self, hist: Tensor, x: Tensor) -> Tuple[Tensor, Tensor]:
        """hist [span, cin] (inputs t-span .. t-1), x [cin] -> (out [cout], new hist)."""
        full = torch.cat([hist, x.unsqueeze(0)], 0)
        cols = [full[i * self.dilation] for i in range(self.taps)]
        # Quantized dynamic Linear needs >= 2-D input: every 1-D call goes through [1, n].
        return self.lin(torch.cat(cols, -1).unsqueeze(0))[0], full[1:]


class AudioEncoder(nn.Module):
    """MESHTALK.md "Audio encoder" (release structure: 5-tap conv then dilated 5-tap convs,
    leaky ReLU 0.2, residual averaging, mean over time, linear), made causal and valid so
    that it streams exactly."""

    def __init__(self, cfg: Config):
        super().__init__()
        m = cfg.model
        self.slope = m.leaky
        ch = m.audio_channels
        self.n_mels = cfg.mel.n_mels
        self.channels = ch
        self.first = TemporalConv(cfg.mel.n_mels, ch, m.audio_first_taps, 1)
        self.convs = nn.ModuleList([TemporalConv(ch, ch, m.audio_taps, d)
                                    for d in m.audio_dilations])
        self.out = nn.Linear(ch, m.audio_code)
        self.receptive = 1 + self.first.span + sum(c.span for c in self.convs)
        hop_ms = 1000 * cfg.mel.hop // cfg.mel.sample_rate
        self.window = (m.context_ms + m.lookahead_ms) // hop_ms + 1
        if self.receptive > self.window:
            raise ValueError(f"audio encoder receptive field {self.receptive} mel frames "
                             f"exceeds the window {self.window}; use smaller dilations")
        self.pool = self.window - self.receptive + 1   # K: top-layer outputs averaged
        spans = [self.first.span * self.n_mels] + [c.span * ch for c in self.convs]
        self.state_sizes: List[int] = spans + [self.pool * ch]
        self.state_size = sum(self.state_sizes)
        # Per-band input normalisation, set from the training data (train.py).
        self.register_buffer("mel_mean", torch.zeros(cfg.mel.n_mels))
        self.register_buffer("mel_std", torch.ones(cfg.mel.n_mels))

    def features(self, x: Tensor) -> Tensor:
        """x [B, L, n_mels] -> top-layer outputs [B, L - receptive + 1, ch]; output i ends
        at input index i + receptive - 1."""
        x = (x - self.mel_mean) / self.mel_std
        h = lrelu(self.first(x), self.slope)
        for conv in self.convs:
            y = lrelu(conv(h), self.slope)
            h = 0.5 * (h[:, conv.span:] + y)
        return h

    def codes(self, mel: Tensor, ends: Tensor) -> Tensor:
        """mel [B, L, n_mels] padded windows, ends [B, T] window end index per frame
        -> codes [B, T, audio_code]. The encoder runs once over the whole input."""
        f = self.features(mel)                                   # [B, L', ch]
        pooled = f.unfold(1, self.pool, 1).mean(-1)               # [B, L'-K+1, ch]
        idx = ends - self.window + 1                              # first feature of window
        g = torch.gather(pooled, 1, idx.unsqueeze(-1).expand(-1, -1, pooled.shape[-1]))
        return self.out(g)

    def step(self, mel: Tensor, state: Tensor) -> Tuple[Tensor, Tensor]:
        """One new mel frame [n_mels] -> (code of the window ending at it, new state)."""
        parts = list(torch.split(state, self.state_sizes))
        new: List[Tensor] = []
        mel = (mel - self.mel_mean) / self.mel_std
        y, hist = self.first.step(parts[0].view(-1, self.n_mels), mel)
        new.append(hist.reshape(-1))
        h = lrelu(y, self.slope)
        i = 1
        for conv in self.convs:
            y, hist = conv.step(parts[i].view(-1, self.channels), h)
            new.append(hist.reshape(-1))
            h = 0.5 * (h + lrelu(y, self.slope))
            i += 1
        ring = torch.cat([parts[i].view(self.pool, self.channels)[1:], h.unsqueeze(0)], 0)
        new.append(ring.reshape(-1))
        code = self.out(ring.transpose(0, 1).mean(-1).unsqueeze(0))[0]
        return code, torch.cat(new)

    def initial_state(self, silence: float) -> Tensor:
        """The state after an unbounded run of digital silence (exact after W frames)."""
        state = torch.zeros(self.state_size)
        mel = torch.full((self.n_mels,), silence)
        for _ in range(self.window):
            _, state = self.step(mel, state)
        return state


def _mlp(sizes: List[int]) -> nn.ModuleList:
    return nn.ModuleList([nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:])])


class ExpressionEncoder(nn.Module):
    """Fully connected layers, then one LSTM, then a linear layer (MESHTALK.md)."""

    def __init__(self, cfg: Config):
        super().__init__()
        m = cfg.model
        self.slope = m.leaky
        self.fc = _mlp([m.vertex_count * 3] + list(m.expr_hidden))
        self.lstm = nn.LSTM(m.expr_hidden[-1], m.expr_lstm, batch_first=True)
        self.out = nn.Linear(m.expr_lstm, m.expr_code)

    def forward(self, x: Tensor) -> Tensor:
        """Normalised meshes [B, T, V*3] -> [B, T, expr_code]."""
        for lin in self.fc:
            x = lrelu(lin(x), self.slope)
        y, _ = self.lstm(x)
        return self.out(y)


class Fusion(nn.Module):
    """[expression code, audio code] -> per-head log-probabilities [B, T, H, C]."""

    def __init__(self, cfg: Config):
        super().__init__()
        m = cfg.model
        self.slope, self.heads, self.classes = m.leaky, m.heads, m.classes
        self.fc = _mlp([m.expr_code + m.audio_code] + list(m.fusion_hidden)
                       + [m.heads * m.classes])

    def forward(self, expr: Tensor, audio: Tensor) -> Tensor:
        x = torch.cat([expr, audio], -1)
        n = len(self.fc)
        for i, lin in enumerate(self.fc):
            x = lin(x)
            if i < n - 1:
                x = lrelu(x, self.slope)
        x = x.view(x.shape[0], x.shape[1], self.heads, self.classes)
        return F.log_softmax(x, -1)


class Decoder(nn.Module):
    """UNet over vertices (MESHTALK.md "Decoder"): template encoder V*3 -> 512 -> 256 -> 128,
    bottleneck [code, template code] -> 128, two LSTM layers, 128 -> 256 -> 512 -> V*3 with
    each output added to the matching encoder activation, and finally to the normalised
    template itself plus a learned per-vertex bias. Works in normalised coordinates."""

    def __init__(self, cfg: Config, code_in: int, displacement: bool = False):
        super().__init__()
        m = cfg.model
        self.slope = m.leaky
        # displacement: the output is the normalised displacement from the template (the
        # caller adds template + expr_mean after scaling by expr_std) and the last skip (the
        # normalised template itself) is not added.
        self.displacement = displacement
        self.v3 = m.vertex_count * 3
        hid = list(m.dec_hidden)
        self.sizes: List[int] = [self.v3] + hid                 # template-code layout
        self.enc = _mlp([self.v3] + hid)
        self.bottleneck = nn.Linear(code_in + hid[-1], hid[-1])
        self.lstm_layers, self.lstm_size = m.dec_lstm_layers, hid[-1]
        self.lstm = nn.LSTM(hid[-1], hid[-1], num_layers=m.dec_lstm_layers, batch_first=True)
        ups = list(reversed(hid))
        self.up = _mlp(ups + [self.v3])
        self.bias = nn.Parameter(torch.zeros(self.v3))
        # Signal propagation of the code path (measured on the real data: with PyTorch's
        # default init and a plain LSTM the time-varying part reaching the last layer was
        # ~1e-4 of the template skips, and the decoder learned to ignore the code): Kaiming
        # init of the bottleneck and up layers, and a residual connection around the LSTMs.
        self.lstm_residual = True
        for lin in list(self.up) + [self.bottleneck]:
            nn.init.kaiming_normal_(lin.weight, a=m.leaky, nonlinearity="leaky_relu")
            nn.init.zeros_(lin.bias)
        # Start as the identity map on the template (output = template + 0).
        nn.init.zeros_(self.up[len(self.up) - 1].weight)
        nn.init.zeros_(self.up[len(self.up) - 1].bias)

    def encode_template(self, tn: Tensor) -> Tensor:
        """Normalised template [B, V*3] -> template code [B, V*3 + sum(hidden)]: the
        template and every encoder activation (the skips)."""
        outs = [tn]
        x = tn
        for lin in self.enc:
            x = lrelu(lin(x), self.slope)
            outs.append(x)
        return torch.cat(outs, -1)

    def forward(self, code: Tensor, tcode: Tensor, hx: Tuple[Tensor, Tensor]
                ) -> Tuple[Tensor, Tuple[Tensor, Tensor]]:
        """code [B, T, code_in], tcode [B, Tc], hx ([layers, B, n], [layers, B, n])
        -> normalised meshes [B, T, V*3] and the new LSTM state."""
        skips = list(torch.split(tcode, self.sizes, -1))
        t = code.shape[1]
        top = skips[-1].unsqueeze(1).expand(-1, t, -1)
        x = lrelu(self.bottleneck(torch.cat([code, top], -1)), self.slope)
        if self.lstm_residual:
            y, hx = self.lstm(x, hx)
            x = x + y
        else:
            x, hx = self.lstm(x, hx)
        n = len(self.up)
        for i, lin in enumerate(self.up):
            x = lin(x)
            if i < n - 1:
                x = lrelu(x, self.slope)
            if i < n - 1 or not self.displacement:
                x = x + skips[len(skips) - 2 - i].unsqueeze(1)
        return x + self.bias, hx

    def zero_state(self, like: Tensor) -> Tuple[Tensor, Tensor]:
        z = like.new_zeros(self.lstm_layers, like.shape[0], self.lstm_size)
        return z, z


class CtxLayer(nn.Module):
    """One context-model layer: per-head masked "current step" weights (head h sees heads
    < h of the layer input for the first layer and <= h later), a dilated tap over the past
    step t - d (all heads, plus the code embedding there), and a 1x1 over the audio code."""

    def __init__(self, heads: int, hidden: int, audio: int, dilation: int, first: bool):
        super().__init__()
        self.heads, self.hidden, self.dilation, self.first = heads, hidden, dilation, first
        self.cur = nn.ModuleList([nn.Linear((h + 1) * hidden, hidden) for h in range(heads)])
        self.past = nn.Linear(heads * hidden * (1 if first else 2), heads * hidden)
        self.audio = nn.Linear(audio, heads * hidden)

    def cur_head(self, h: int, x: Tensor) -> Tensor:
        out = torch.zeros(0)
        for j, lin in enumerate(self.cur):
            if j == h:
                out = lin(x)
        return out


class ContextModel(nn.Module):
    """Autoregressive prior p(c | a) = prod_t prod_h p(c_t,h | c_<t, c_t,<h, a_<=t)
    (paper §3.2, eq. 4): embedding, layers with kernel 2 and dilations 1,2,4,8, and a per-
    head output layer that also sees the audio code."""

    def __init__(self, cfg: Config):
        super().__init__()
        m = cfg.model
        self.heads, self.classes, self.hidden = m.heads, m.classes, m.ctx_hidden
        self.slope = m.leaky
        self.emb = nn.Embedding(m.heads * m.classes, m.ctx_hidden)
        self.layers = nn.ModuleList([CtxLayer(m.heads, m.ctx_hidden, m.audio_code, d, i == 0)
                                     for i, d in enumerate(m.ctx_dilations)])
        self.out = nn.ModuleList([nn.Linear(m.ctx_hidden, m.classes) for _ in range(m.heads)])
        self.out_audio = nn.Linear(m.audio_code, m.heads * m.classes)
        self.max_dilation = max(m.ctx_dilations)
        self.n_layers = len(m.ctx_dilations)
        self.register_buffer("offsets", torch.arange(m.heads) * m.classes, persistent=False)
        self.state_size = self.n_layers * self.max_dilation * m.heads * m.ctx_hidden
        # The per-head weights stacked into tensors for step() (pack_step(), at export): a
        # TorchScript loop can index a tensor with the head number, but not a ModuleList, so
        # without them step() finds head h's Linear by iterating the list (O(H^2) per frame).
        # Plain attributes, not parameters or buffers: not in checkpoints.
        self.step_cur_w = torch.zeros(0)   # [layers, H, D, H*D], head h uses columns < (h+1)*D
        self.step_cur_b = torch.zeros(0)   # [layers, H, D]
        self.step_out_w = torch.zeros(0)   # [H, C, D]
        self.step_out_b = torch.zeros(0)   # [H, C]

    @torch.jit.ignore
    def pack_step(self) -> None:
        """Copies the per-head `cur` and `out` Linear weights into the stacked tensors step()
        uses. Call after the weights are final (export); float, whatever quantization follows."""
        hh, d_ = self.heads, self.hidden
        with torch.no_grad():
            w = torch.zeros(self.n_layers, hh, d_, hh * d_)
            b = torch.zeros(self.n_layers, hh, d_)
            for li, layer in enumerate(self.layers):
                for h, lin in enumerate(layer.cur):
                    w[li, h, :, : (h + 1) * d_] = lin.weight
                    b[li, h] = lin.bias
            self.step_cur_w, self.step_cur_b = w.contiguous(), b
            self.step_out_w = torch.stack([lin.weight for lin in self.out], 0).clone()
            self.step_out_b = torch.stack([lin.bias for lin in self.out], 0).clone()

    def embed(self, codes: Tensor) -> Tensor:
        return self.emb(codes + self.offsets)

    def out_head(self, h: int, x: Tensor) -> Tensor:
        out = torch.zeros(0)
        for j, lin in enumerate(self.out):
            if j == h:
                out = lin(x)
        return out

    def forward(self, codes: Tensor, audio: Tensor) -> Tensor:
        """Teacher-forced logits: codes [B, T, H] long, audio [B, T, A] -> [B, T, H, C]."""
        b, t, hh = codes.shape
        d_ = self.hidden
        e = self.embed(codes)                                          # [B, T, H, D]
        ef = e.reshape(b, t, hh * d_)
        s = torch.cat([e.new_zeros(b, t, 1, d_), e[:, :, :-1]], 2)     # heads shifted by 1
        x = e
        for layer in self.layers:
            d = layer.dilation
            pe = torch.cat([e.new_zeros(b, d, hh * d_), ef[:, : t - d]], 1) if d < t \
                else e.new_zeros(b, t, hh * d_)
            if layer.first:
                pin = pe
                cin = s
            else:
                xf = x.reshape(b, t, hh * d_)
                px = torch.cat([e.new_zeros(b, d, hh * d_), xf[:, : t - d]], 1) if d < t \
                    else e.new_zeros(b, t, hh * d_)
                pin = torch.cat([px, pe], -1)
                cin = x
            base = (layer.past(pin) + layer.audio(audio)).view(b, t, hh, d_)
            cur = torch.stack([lin(cin[:, :, : h + 1].reshape(b, t, (h + 1) * d_))
                               for h, lin in enumerate(layer.cur)], 2)
            y = lrelu(base + cur, self.slope)
            x = y if layer.first else x + y
        logits = torch.stack([lin(x[:, :, h]) for h, lin in enumerate(self.out)], 2)
        return logits + self.out_audio(audio).view(b, t, hh, self.classes)

    def step_bases(self, audio: Tensor, state: Tensor) -> Tuple[Tensor, Tensor]:
        """The part of a frame's step that does not depend on this frame's codes: each layer's
        past tap and audio term, bases [n_layers, H, D], and the output layer's audio term
        oa [H, C]. The head-by-head rest of step() is what the C++ runtime runs natively on
        the pack_step() weights (inference/src/context_heads.cpp)."""
        hh, d_, dm = self.heads, self.hidden, self.max_dilation
        hist = state.view(self.n_layers, dm, hh * d_)
        bases: List[Tensor] = []
        for li, layer in enumerate(self.layers):
            pe = hist[0, dm - layer.dilation]
            pin = pe if layer.first else torch.cat([hist[li, dm - layer.dilation], pe], -1)
            bases.append((layer.past(pin.unsqueeze(0)) + layer.audio(audio.unsqueeze(0))).view(hh, d_))
        oa = self.out_audio(audio.unsqueeze(0)).view(hh, self.classes)
        return torch.stack(bases, 0), oa

    def step(self, audio: Tensor, gumbel: Tensor, state: Tensor) -> Tuple[Tensor, Tensor, Tensor]:
        """One frame of sampling, head by head. audio [A], gumbel [H, C] (zeros: argmax),
        state [n_layers * max_dilation * H * D] (history of every layer's input; zeros at
        the start) -> (codes [H] long, logits [H, C], new state)."""
        hh, d_, dm = self.heads, self.hidden, self.max_dilation
        hist = state.view(self.n_layers, dm, hh * d_)
        bases_t, oa = self.step_bases(audio, state)
        bases = bases_t.unbind(0)
        e = torch.zeros(hh + 1, d_)        # row 0: the zero "head -1"; row h+1: head h
        xs = [torch.zeros(hh, d_) for _ in range(self.n_layers + 1)]
        codes = torch.zeros(hh, dtype=torch.long)
        logits = torch.zeros(hh, self.classes)
        packed = self.step_cur_w.numel() > 0
        for h in range(hh):
            x = torch.zeros(d_)
            n = (h + 1) * d_
            if packed:
                for li in range(self.n_layers):   # layer 0 is the first (masked: heads < h)
                    cin = e[: h + 1].reshape(-1) if li == 0 else xs[li][: h + 1].reshape(-1)
                    y = torch.addmv(self.step_cur_b[li, h], self.step_cur_w[li, h, :, :n], cin)
                    y = lrelu(bases[li][h] + y, self.slope)
                    x = y if li == 0 else xs[li][h] + y
                    xs[li + 1][h] = x
                lg = torch.addmv(self.step_out_b[h], self.step_out_w[h], x) + oa[h]
            else:
                for li, lay in enumerate(self.layers):
                    cin = e[: h + 1].reshape(-1) if lay.first else xs[li][: h + 1].reshape(-1)
                    y = lrelu(bases[li][h] + lay.cur_head(h, cin.unsqueeze(0))[0], self.slope)
                    x = y if lay.first else xs[li][h] + y
                    xs[li + 1][h] = x
                lg = self.out_head(h, x.unsqueeze(0))[0] + oa[h]
            c = torch.argmax(lg + gumbel[h])
            codes[h] = c
            logits[h] = lg
            e[h + 1] = self.emb(c + self.offsets[h])
        xs[0] = e[1:]
        now = torch.stack([xs[li].reshape(-1) for li in range(self.n_layers)], 0)
        new = torch.cat([hist[:, 1:], now.unsqueeze(1)], 1)
        return codes, logits, new.reshape(-1)
