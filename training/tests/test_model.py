"""Model shapes, exact streaming, and the context model's masking."""
import pytest
import torch
from torch import nn

from training.config import default, tiny
from training.model import MeshTalk, RegressionBaseline, gumbel_noise


@pytest.fixture(scope="module")
def sut():
    torch.manual_seed(0)
    return MeshTalk(tiny()).eval()


def _trained_like(model):
    """Decoder output layer starts at zero; give it weights so decode tests are not trivial."""
    torch.manual_seed(1)
    last = model.decoder.up[len(model.decoder.up) - 1]
    nn.init.normal_(last.weight, std=0.05)
    return model


def test_shapes(sut):
    cfg = tiny()
    v, h, c, a = 6706, cfg.model.heads, cfg.model.classes, cfg.model.audio_code
    mel = torch.randn(150, 80)
    t = 40
    with torch.no_grad():
        au = sut.audio_codes(mel, t)
        assert au.shape == (t, a)
        codes = sut.sample(au, gumbel_noise((t, h, c), 0))
        assert codes.shape == (t, h) and codes.dtype == torch.long
        assert sut.context_logits(codes, au).shape == (t, h, c)
        tmpl = torch.randn(v, 3)
        meshes = sut.decode(codes, tmpl)
        assert meshes.shape == (t, v, 3)
        assert sut.encode(meshes, au, tmpl).shape == (t, h)
        assert sut.animate(mel, tmpl, torch.zeros(t, h, c)).shape == (t, v, 3)


def test_default_config_sizes():
    cfg = default()
    sut = MeshTalk(cfg)
    assert (cfg.model.vertex_count, cfg.model.heads, cfg.model.classes) == (6706, 16, 128)
    assert sut.audio.window == 61           # 500 ms before, the frame, 100 ms after
    assert sut.audio.receptive <= sut.audio.window
    assert sut.context.state_size == 4 * 8 * 16 * 64


def test_audio_streaming_equals_whole_window(sut):
    torch.manual_seed(2)
    mel = torch.randn(230, 80) * 3 - 6
    t = 60
    with torch.no_grad():
        whole = sut.audio_codes(mel, t)
        ends = sut.mel_ends(t) - sut.context_frames       # push index of frame t's code
        state = sut.audio_initial_state()
        outs = []
        for j in range(int(ends[-1]) + 1):
            frame = mel[j] if j < mel.shape[0] else torch.full((80,), sut.silence)
            code, state = sut.audio_push(frame, state)
            outs.append(code)
        streamed = torch.stack(outs)[ends]
    assert float((streamed - whole).abs().max()) < 1e-5


def test_audio_code_depends_exactly_on_its_window(sut):
    """Frame t's code sees mel frames j(t)-50 .. j(t)+10 and nothing else."""
    torch.manual_seed(3)
    mel = torch.randn(200, 80)
    t = 30
    j = int(sut.mel_ends(t + 1)[t]) - sut.context_frames - sut.lookahead_frames   # j(t) = 100
    assert j == 100
    with torch.no_grad():
        ref = sut.audio_codes(mel, t + 1)[t]
        for k, changes in ((j - 51, False), (j + 11, False), (j - 50, True), (j + 10, True)):
            m2 = mel.clone()
            m2[k] += 5.0
            moved = float((sut.audio_codes(m2, t + 1)[t] - ref).abs().max())
            assert (moved > 1e-6) == changes, (k, moved)


def test_context_masking_is_real(sut):
    cfg = tiny()
    h, c = cfg.model.heads, cfg.model.classes
    torch.manual_seed(4)
    t_len = 20
    au = torch.randn(t_len, cfg.model.audio_code)
    codes = torch.randint(0, c, (t_len, h))
    with torch.no_grad():
        ref = sut.context_logits(codes, au)
        for t in (0, 7, 19):
            for head in range(h):
                changed = codes.clone()
                changed[t, head] = (changed[t, head] + 1 + head) % c
                out = sut.context_logits(changed, au)
                assert torch.equal(out[:t], ref[:t]), "a logit before t changed"
                assert torch.equal(out[t, :head + 1], ref[t, :head + 1]), \
                    "a logit of an earlier (or the same) head at t changed"
                later = torch.cat([out[t, head + 1:].flatten(), out[t + 1:].flatten()])
                ref_later = torch.cat([ref[t, head + 1:].flatten(), ref[t + 1:].flatten()])
                if later.numel():
                    assert not torch.equal(later, ref_later), "change had no effect at all"


def test_context_streaming_equals_whole(sut):
    cfg = tiny()
    h, c = cfg.model.heads, cfg.model.classes
    torch.manual_seed(5)
    t_len = 25
    au = torch.randn(t_len, cfg.model.audio_code)
    g = gumbel_noise((t_len, h, c), 7)
    with torch.no_grad():
        codes = sut.sample(au, g)
        whole = sut.context_logits(codes, au)
        state = sut.context_initial_state()
        for t in range(t_len):
            ct, logits, state = sut.context_step(au[t], g[t], state)
            assert torch.equal(ct, codes[t])
            assert float((logits - whole[t]).abs().max()) < 1e-5
        assert torch.equal((whole + g).argmax(-1), codes)


def test_decoder_streaming_equals_whole():
    sut = _trained_like(MeshTalk(tiny()).eval())
    cfg = tiny()
    torch.manual_seed(6)
    codes = torch.randint(0, cfg.model.classes, (15, cfg.model.heads))
    tmpl = torch.randn(6706, 3) * 50
    with torch.no_grad():
        whole = sut.decode(codes, tmpl)
        tcode = sut.encode_template(tmpl)
        state = sut.decoder_initial_state()
        for t in range(15):
            mesh, state = sut.decode_step(codes[t], tcode, state)
            assert float((mesh - whole[t]).abs().max()) < 1e-4


def test_dynamic_quantization_reaches_every_linear_and_lstm():
    for model in (MeshTalk(tiny()), RegressionBaseline(tiny())):
        q = torch.quantization.quantize_dynamic(model, {nn.Linear, nn.LSTM}, dtype=torch.qint8)
        float_left = [n for n, m in q.named_modules()
                      if type(m) in (nn.Linear, nn.LSTM, nn.Conv1d)]
        assert float_left == []
        assert not any(isinstance(m, nn.Conv1d) for m in model.modules())


def test_gumbel_noise_matches_the_cpp_runtime():
    # tests/runtime/runtime_test.cpp Gumbel.IsCounterBasedAndMatchesThePythonTranscription
    # checks the same numbers in the C++ runtime.
    g = gumbel_noise((4, 4, 16), 1)
    assert abs(float(g[0, 0, 0]) - 0.0008429) < 1e-6
    assert abs(float(g[0, 0, 1]) - 0.4445854) < 1e-6
    assert abs(float(g[0, 3, 15]) - 1.6484616) < 1e-6
    assert abs(float(g[3].reshape(-1)[5]) - 0.6283937) < 1e-6
    # Counter-based: a prefix of a longer sequence is the shorter sequence.
    assert torch.equal(gumbel_noise((2, 4, 16), 1), gumbel_noise((5, 4, 16), 1)[:2])
    assert g.dtype == torch.float32
    assert abs(float(gumbel_noise((200, 8, 64), 3).mean()) - 0.5772) < 0.01


def test_audio_window_code_is_the_frames_code_from_its_window(sut):
    torch.manual_seed(4)
    mel = torch.randn(200, 80) * 3 - 6
    t = 50
    with torch.no_grad():
        whole = sut.audio_codes(mel, t)
        padded = sut.pad_mel(mel, t)
        ends = sut.mel_ends(t)
        w = sut.audio.window
        for f in (0, 7, 49):
            e = int(ends[f])
            got = sut.audio_window_code(padded[e - w + 1: e + 1])
            assert (got - whole[f]).abs().max() < 1e-5


def test_packed_context_step_equals_the_module_list_step():
    torch.manual_seed(5)
    plain = MeshTalk(tiny()).eval()
    packed = MeshTalk(tiny()).eval()
    packed.load_state_dict(plain.state_dict())
    packed.context.pack_step()
    h, c = plain.heads, plain.context.classes
    a = torch.randn(30, tiny().model.audio_code)
    g = gumbel_noise((30, h, c), 3)
    with torch.no_grad():
        s1, s2 = plain.context_initial_state(), packed.context_initial_state()
        for t in range(30):
            c1, l1, s1 = plain.context_step(a[t], g[t], s1)
            c2, l2, s2 = packed.context_step(a[t], g[t], s2)
            assert torch.equal(c1, c2)
            assert (l1 - l2).abs().max() < 1e-5
            assert (s1 - s2).abs().max() < 1e-5
    scripted = torch.jit.script(packed)
    with torch.no_grad():
        c3, l3, _ = scripted.context_step(a[0], g[0], scripted.context_initial_state())
        c4, l4, _ = plain.context_step(a[0], g[0], plain.context_initial_state())
    assert torch.equal(c3, c4) and (l3 - l4).abs().max() < 1e-5
