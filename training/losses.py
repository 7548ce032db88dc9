"""The losses of the three training stages: step 1 (paper §3.1, the cross-modality loss),
the regression baseline, step 2 (the context model's cross-entropy)."""
from __future__ import annotations

from typing import Dict

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .config import Config
from .model import MeshTalk, RegressionBaseline, gumbel_softmax_st


def region_weights(mask: Tensor, low: float) -> Tensor:
    return low + (1.0 - low) * mask.clamp(0, 1)


def weighted_mse(pred: Tensor, gt: Tensor, w: Tensor) -> Tensor:
    """Mean over frames of sum_v w_v |pred_v - gt_v|^2 / sum_v w_v  (mm^2)."""
    d = ((pred - gt) ** 2).sum(-1)                                 # [..., V]
    return (d * w).sum(-1).mean() / w.sum()


class Step1Loss(nn.Module):
    """Step 1 (paper §3.1, eq. 3): L = L_xMod(mouth) + L_xMod(upper face) + L_eyelid +
    L_recon (release). The audio and expression encoders run once per segment; the three
    decodes (reconstruction, audio->mouth, expression->upper face) share one decoder call
    and one template encoding per segment."""

    def __init__(self, model: MeshTalk, masks: Dict[str, Tensor], cfg: Config):
        super().__init__()
        self.audio, self.expr, self.fusion, self.decoder = (model.audio, model.expr,
                                                            model.fusion, model.decoder)
        self.register_buffer("mean", model.vertex_mean.clone())
        self.register_buffer("std", model.vertex_std.clone())
        self.register_buffer("emean", model.expr_mean.clone())
        self.register_buffer("estd", model.expr_std.clone())
        low = cfg.train.region_low
        self.register_buffer("w_mouth", region_weights(masks["mouth"], low))
        self.register_buffer("w_upper", region_weights(masks["upper_face"],
                                                       cfg.train.upper_low))
        self.register_buffer("w_eyelid", (masks["eyelids"] > 0.5).float())
        # Region normalisation. Each term's value when predicting the static mean
        # displacement is sum_v w_v |expr_std_v|^2 / sum_v w_v. On the narrow face the mouth
        # holds ~96 % of the motion variance and the eyelids ~1 % (rec 2.24, eyelid 0.24
        # mm^2 per vertex), so with plain mm^2 terms the eyelids' and brows' gradient is
        # drowned by the mouth's and the upper face is never learnt. With region_norm each
        # term is scaled by max(1, base(rec) / base(term)) (narrow face: mouth 1, upper face
        # 4.86, eyelids 5.20), so the upper-face and eyelid terms start as large as rec.
        var = self.estd.square().sum(-1)                     # [V] mm^2
        base = lambda w: float((var * w).sum() / w.sum().clamp_min(1e-12))  # noqa: E731
        b_rec = base(torch.ones_like(var))
        scale = [1.0, 1.0, 1.0]
        if cfg.train.region_norm:
            # Only up-weights: the mouth term (base above rec's) keeps 1, else the lips
            # get worse (measured, 600 it.: lip 3.2 -> 4.1 mm with the mouth at 0.67).
            scale = [max(1.0, b_rec / max(base(w), 1e-12))
                     for w in (self.w_mouth, self.w_upper, self.w_eyelid)]
        self.register_buffer("region_scale", torch.tensor(scale), persistent=False)
        self.tau = cfg.train.gumbel_tau
        self.noise = cfg.train.gumbel_noise
        self.tr = cfg.train
        self.v = cfg.model.vertex_count
        self.heads, self.classes = cfg.model.heads, cfg.model.classes
        # Code usage of the reconstruction branch's argmax codes: running histogram per head
        # (decay 0.95 per iteration), for the progress bar and the log.
        self.register_buffer("usage", torch.zeros(self.heads, self.classes), persistent=False)

    def set_iter(self, it: int, iters: int) -> None:
        ramp = self.tr.gumbel_anneal * iters
        self.noise = self.tr.gumbel_noise * (min(1.0, it / ramp) if ramp > 0 else 1.0)

    def usage_stats(self) -> Dict:
        """Per head: codes with > 1 % of the recent argmax codes, and the perplexity
        exp(entropy) of their distribution."""
        p = self.usage / self.usage.sum(-1, keepdim=True).clamp_min(1e-12)
        ent = -(p * p.clamp_min(1e-12).log()).sum(-1)
        return {"codes_used": [int(x) for x in (p > 0.01).sum(-1)],
                "code_perplexity": [round(float(x), 2) for x in ent.exp()]}

    def norm(self, x):
        return ((x - self.mean) / self.std).flatten(-2)

    def forward(self, mel, ends, meshes, template, hard: bool = False):
        b, t = meshes.shape[:2]
        ea = self.audio.codes(mel, ends)                      # [B, T, A]   once
        # Expression input: normalised displacement from the person's template.
        xin = (((meshes - template.unsqueeze(1)) - self.emean) / self.estd).flatten(-2)
        ex = self.expr(xin)                                   # [B, T, E]   once
        perm = torch.roll(torch.arange(b, device=mel.device), 1)
        logp = torch.cat([self.fusion(ex, ea),                # reconstruction
                          self.fusion(ex[perm], ea),          # correct audio, other expr
                          self.fusion(ex, ea[perm])], 0)      # correct expr, other audio
        if self.training:
            with torch.no_grad():
                c = logp[:b].argmax(-1).reshape(-1, self.heads)           # [B*T, H]
                hist = F.one_hot(c, self.classes).sum(0).to(self.usage.dtype)
                self.usage.mul_(0.95).add_(hist)
        code = gumbel_softmax_st(logp, self.tau, hard, self.noise).flatten(-2)
        tcode = self.decoder.encode_template(self.norm(template))          # once per seq
        out, _ = self.decoder(code, tcode.repeat(3, 1), self.decoder.zero_state(code))
        # The decoder outputs the normalised displacement from the template: mesh =
        # template + out * expr_std + expr_mean. Squared error in mm per vertex.
        pred = (template.unsqueeze(1) + out.view(3, b, t, self.v, 3) * self.estd
                + self.emean)                                # [3, B, T, V, 3]
        d = (pred - meshes.unsqueeze(0)).square().sum(-1)    # [3, B, T, V]
        l_rec = d[0].mean()
        l_mouth = (d[1] * self.w_mouth).sum(-1).mean() / self.w_mouth.sum()
        l_upper = (d[2] * self.w_upper).sum(-1).mean() / self.w_upper.sum()
        l_eye = (d[2] * self.w_eyelid).sum(-1).mean() / self.w_eyelid.sum().clamp_min(1)
        sc = self.region_scale
        total = (self.tr.w_xmod * (sc[0] * l_mouth + sc[1] * l_upper)
                 + self.tr.w_eyelid * sc[2] * l_eye + self.tr.w_recon * l_rec)
        # Code usage (the diversity loss of wav2vec 2.0 for its Gumbel quantizer): per head,
        # 1 - perplexity / C of the batch-mean soft distribution of the reconstruction
        # branch. A code whose probability is ~0 everywhere gets no straight-through
        # gradient and never comes back; this term keeps the marginal spread out.
        pm = logp[:b].exp().mean((0, 1))                       # [H, C]
        ppl = torch.exp(-(pm * pm.clamp_min(1e-12).log()).sum(-1))
        l_use = (1.0 - ppl / self.classes).mean()
        if self.tr.w_usage > 0:
            total = total + self.tr.w_usage * l_use
        return total, torch.stack([l_rec, l_mouth, l_upper, l_eye, l_use]).detach()


STEP1_NAMES = ["rec", "mouth", "upper", "eyelid", "usage"]


class BaselineLoss(nn.Module):
    def __init__(self, model: RegressionBaseline, masks, cfg: Config):
        super().__init__()
        self.model = model
        self.register_buffer("w_mouth", region_weights(masks["mouth"], cfg.train.region_low))

    def forward(self, mel, ends, meshes, template, hard: bool = False):
        out = self.model.run_batch(mel, ends, template)
        l_rec = ((out - meshes) ** 2).sum(-1).mean()
        l_mouth = weighted_mse(out, meshes, self.w_mouth)
        return l_rec + l_mouth, torch.stack([l_rec, l_mouth]).detach()


class Step2Loss(nn.Module):
    """Teacher-forced cross-entropy of the context model. In training mode, `code_noise` of
    the input codes are replaced by uniformly drawn classes; the targets stay the true codes,
    so the model learns to predict from a history that is not always right, as when it
    samples its own."""

    def __init__(self, context, code_noise: float = 0.0):
        super().__init__()
        self.context = context
        self.code_noise = code_noise

    def forward(self, codes, audio, mask):
        inputs = codes
        if self.training and self.code_noise > 0:
            flip = torch.rand(codes.shape, device=codes.device) < self.code_noise
            inputs = torch.where(flip, torch.randint_like(codes, self.context.classes), codes)
        logits = self.context(inputs, audio)                   # [B, T, H, C]
        ce = F.cross_entropy(logits.flatten(0, 2), codes.flatten(), reduction="none")
        ce = ce.view(codes.shape)
        m = mask.unsqueeze(-1).expand_as(ce)
        loss = (ce * m).sum() / m.sum().clamp_min(1)
        return loss, loss.detach().unsqueeze(0)
