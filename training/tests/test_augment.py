"""Waveform augmentation (training/augment.py) and its use by the training sampler and the
step-2 audio variants; the degraded-copies command line."""
import json
import math

import numpy as np
import pytest
import torch

from training import augment as aug
from training.config import apply_overrides, tiny
from training.data import Dataset, SegmentSampler, padded_mel
from training.mel import augment_log_mel, silence_value, visual_to_mel, write_wav

SR = 16000
# Every waveform effect off and never clean: a config that fires exactly what a test sets.
NONE = ["train.aug_p_clean=0", "train.aug_p_noise=0", "train.aug_p_reverb=0",
        "train.aug_p_telephone=0", "train.aug_p_wideband=0", "train.aug_p_eq=0",
        "train.aug_p_clip=0", "train.aug_p_level=0", "train.aug_p_speed=0"]
ALL_ON = ["train.aug_p_clean=0", "train.aug_p_noise=1", "train.aug_p_reverb=1",
          "train.aug_p_telephone=0.5", "train.aug_p_wideband=0.5", "train.aug_p_eq=1",
          "train.aug_p_clip=1", "train.aug_p_level=1", "train.aug_p_speed=1"]


def speechlike(rng, seconds=2.0):
    """Syllable-like bursts of a harmonic tone with pauses between them."""
    t = np.arange(int(seconds * SR)) / SR
    env = (np.sin(2 * np.pi * 3.0 * t) > 0.3).astype(np.float64)
    x = env * sum(np.sin(2 * np.pi * 140 * h * t + rng.uniform(0, 6)) / h for h in (1, 2, 3))
    return (0.2 * x).astype(np.float32)


def band_energy(x, lo, hi):
    spec = np.abs(np.fft.rfft(x.astype(np.float64))) ** 2
    f = np.fft.rfftfreq(x.size, 1 / SR)
    return float(spec[(f >= lo) & (f < hi)].sum())


def schroeder_rt60(h, lo_db=-5.0, hi_db=-35.0):
    """RT60 from Schroeder's backward-integrated energy decay curve, a line fitted between
    lo_db and hi_db (T30) and extrapolated to -60 dB."""
    e = np.cumsum((h.astype(np.float64) ** 2)[::-1])[::-1]
    level = 10 * np.log10(e / e[0])
    i0, i1 = int(np.argmax(level <= lo_db)), int(np.argmax(level <= hi_db))
    slope = np.polyfit(np.arange(i0, i1) / SR, level[i0:i1], 1)[0]
    return -60.0 / slope


# -- noise ---------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["white", "pink", "babble"])
@pytest.mark.parametrize("snr", [5.0, 20.0, 40.0])
def test_noise_is_added_at_the_requested_snr(kind, snr):
    rng = np.random.default_rng(1)
    x = speechlike(rng)
    others = [speechlike(np.random.default_rng(k), 1.3) for k in range(2, 8)]
    noise = {"white": lambda: aug.white_noise(rng, x.size),
             "pink": lambda: aug.pink_noise(rng, x.size),
             "babble": lambda: aug.babble(rng, others, x.size, 4)}[kind]()

    sut = aug.add_noise(x, noise, snr)

    added = sut.astype(np.float64) - x
    measured = 10 * math.log10(np.mean(x.astype(np.float64) ** 2) / np.mean(added ** 2))
    assert measured == pytest.approx(snr, abs=0.5)


def test_a_plans_noise_snr_is_against_the_utterances_active_level():
    x = speechlike(np.random.default_rng(3))
    plan = aug.WavePlan(seed=5, noise="pink", snr_db=10.0)
    ref = aug.active_power(x)

    sut = aug.apply_plan(plan, x, (), ref)

    added = sut.astype(np.float64) - x
    assert 10 * math.log10(ref / np.mean(added ** 2)) == pytest.approx(10.0, abs=0.5)
    assert ref > 1.2 * np.mean(x.astype(np.float64) ** 2)   # the pauses do not count


def test_pink_noise_falls_3_db_per_octave():
    sut = aug.pink_noise(np.random.default_rng(2), 8 * SR)

    octaves = [band_energy(sut, f, 2 * f) / f for f in (125, 250, 500, 1000, 2000)]
    slopes = 10 * np.log10(np.array(octaves[1:]) / octaves[:-1])   # dB per octave, per Hz
    assert np.allclose(slopes, -3.0, atol=0.5)
    assert np.sqrt(np.mean(sut.astype(np.float64) ** 2)) == pytest.approx(1.0, rel=1e-3)


def test_babble_is_the_given_talkers_at_random_offsets():
    talker = aug.white_noise(np.random.default_rng(4), SR)

    def best_match(x):
        """max over circular shifts of the normalised correlation of x[:SR] and talker."""
        c = np.fft.irfft(np.fft.rfft(x[:SR]) * np.conj(np.fft.rfft(talker)), SR)
        return float(c.max() / (np.linalg.norm(x[:SR]) * np.linalg.norm(talker)))

    one = aug.babble(np.random.default_rng(5), [talker], 2 * SR, 1)
    four = aug.babble(np.random.default_rng(5), [talker], 2 * SR, 4)

    assert best_match(one) == pytest.approx(1.0, abs=1e-4)
    assert np.array_equal(one[:SR], one[SR:])            # a shorter talker wraps round
    assert best_match(four) < 0.7                        # four of them, none dominant
    assert np.sqrt(np.mean(four.astype(np.float64) ** 2)) == pytest.approx(1.0, rel=1e-3)


# -- reverberation ---------------------------------------------------------------------------
@pytest.mark.parametrize("rt60", [0.1, 0.3, 0.5, 0.8])
@pytest.mark.parametrize("drr", [0.0, 10.0])
def test_impulse_response_decays_at_the_requested_rt60(rt60, drr):
    for seed in range(5):
        sut = aug.reverb_ir(np.random.default_rng(seed), rt60, drr)

        assert schroeder_rt60(sut) == pytest.approx(rt60, rel=0.15)
        assert sut[0] == 1.0
        rev = np.sum(sut[1:].astype(np.float64) ** 2)
        assert 10 * math.log10(1.0 / rev) == pytest.approx(drr, abs=0.01)


def test_impulse_response_has_sparse_early_reflections():
    sut = aug.reverb_ir(np.random.default_rng(7), 0.5, 0.0)

    early = np.abs(sut[16: 800])   # 1-50 ms
    tail_rms = np.sqrt(np.mean(sut[16:800] ** 2))
    assert 3 <= np.sum(early > 2.5 * tail_rms) <= 12


def test_reverberation_is_causal_and_keeps_the_direct_sound_in_place():
    x = np.zeros(4000, np.float32)
    x[1000] = 1.0
    sut = aug.convolve(x, aug.reverb_ir(np.random.default_rng(1), 0.3, 10.0))

    assert np.max(np.abs(sut[:1000])) < 1e-6 and sut[1000] == pytest.approx(1.0, abs=1e-5)


# -- band limits and EQ ------------------------------------------------------------------------
def test_telephone_band_removes_energy_below_300_and_above_3400_hz():
    x = aug.white_noise(np.random.default_rng(1), 2 * SR)

    sut = aug.telephone(x)

    assert band_energy(sut, 0, 300) < 1e-3 * band_energy(x, 0, 300)
    assert band_energy(sut, 3400, 8000) < 1e-3 * band_energy(x, 3400, 8000)
    assert band_energy(sut, 400, 3300) == pytest.approx(band_energy(x, 400, 3300), rel=0.02)


def test_wideband_low_pass_ends_at_its_cutoff():
    x = aug.white_noise(np.random.default_rng(2), 2 * SR)

    sut = aug.wideband(x, 7200.0)

    assert band_energy(sut, 7200, 8000) < 1e-3 * band_energy(x, 7200, 8000)
    assert band_energy(sut, 200, 6800) == pytest.approx(band_energy(x, 200, 6800), rel=0.02)


def test_tilt_and_peaking_eq_change_the_level_by_their_gains():
    t = np.arange(SR) / SR
    tone = lambda f: np.sin(2 * np.pi * f * t).astype(np.float32)   # noqa: E731
    db = lambda a, b: 10 * math.log10(np.mean(a.astype(np.float64) ** 2)   # noqa: E731
                                      / np.mean(b.astype(np.float64) ** 2))
    assert db(aug.spectral_tilt(tone(4000), 3.0), tone(4000)) == pytest.approx(6.0, abs=0.1)
    assert db(aug.spectral_tilt(tone(500), 3.0), tone(500)) == pytest.approx(-3.0, abs=0.1)
    assert db(aug.peaking_eq(tone(2000), 2000, -6.0, 1.0), tone(2000)) == \
        pytest.approx(-6.0, abs=0.1)
    assert db(aug.peaking_eq(tone(200), 2000, -6.0, 1.0), tone(200)) == \
        pytest.approx(0.0, abs=0.2)


def test_clipping_flattens_only_the_peaks():
    x = speechlike(np.random.default_rng(1))

    sut = aug.hard_clip(x, 3.0)

    assert np.max(np.abs(sut)) == pytest.approx(np.max(np.abs(x)) * 10 ** (-3 / 20), rel=1e-5)
    assert np.mean(sut != x) < 0.2


# -- speed -------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed", [0.9, 1.0, 1.1])
def test_speed_perturbation_moves_a_click_train_to_the_scaled_times(speed):
    clicks = [2000, 9000, 17000, 30001]
    x = np.zeros(32000, np.float32)
    x[clicks] = 1.0

    sut = aug.speed_resample(x, speed)

    assert sut.size == (x.size - 1) // speed + 1
    for c in clicks:
        want = c / speed
        lo = int(want) - 20
        assert lo + int(np.argmax(sut[lo: lo + 40])) == pytest.approx(want, abs=1.0)


def test_speed_perturbation_scales_a_tones_frequency_without_aliasing():
    t = np.arange(SR) / SR
    x = np.sin(2 * np.pi * 1000 * t).astype(np.float32)
    high = np.sin(2 * np.pi * 7600 * t).astype(np.float32)

    sut = aug.speed_resample(x, 1.1)
    folded = aug.speed_resample(high, 1.1)   # 8360 Hz after: above Nyquist, must vanish

    assert band_energy(sut, 1090, 1110) > 0.95 * band_energy(sut, 0, 8000)
    assert np.mean(folded.astype(np.float64) ** 2) < 1e-3 * np.mean(high ** 2.0)


# -- plans ---------------------------------------------------------------------------------------
def test_the_same_seed_gives_the_same_output_and_another_seed_another():
    cfg = apply_overrides(tiny(), ALL_ON)
    x = speechlike(np.random.default_rng(1))
    others = [speechlike(np.random.default_rng(k), 1.0) for k in (2, 3)]

    def run(seed):
        plan = aug.draw_plan(np.random.default_rng(seed), cfg.train)
        pre = plan.preroll()
        src = np.concatenate([np.zeros(pre, np.float32), x, np.zeros(aug.POSTROLL, np.float32)])
        return plan, aug.apply_plan(plan, src, others)

    a, b, c = run(1), run(1), run(2)
    assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert a[0] != c[0] and not np.allclose(a[1][: c[1].size], c[1][: a[1].size])


def test_aug_wave_off_draws_nothing_and_p_clean_one_gives_no_plan():
    rng = np.random.default_rng(1)
    off = apply_overrides(tiny(), ["train.aug_wave=false"]).train
    clean = apply_overrides(tiny(), ["train.aug_p_clean=1"]).train
    state = rng.bit_generator.state

    assert aug.draw_plan(rng, off) is None
    assert rng.bit_generator.state == state
    assert aug.draw_plan(rng, clean) is None


# -- the training sampler ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def train_ds(dataset_dir, face):
    return Dataset(dataset_dir, "train", tiny(), face, keep_audio=True)


def old_batch(ds, cfg, seed, n):
    """The batch of the mel-only augmentation, transcribed from before the waveform one."""
    rng = np.random.default_rng([seed, 0])
    seg, t = cfg.train.segment, cfg.train
    ok = [i for i, s in enumerate(ds.sequences) if s.frames >= seg]
    idx = rng.choice(ok, size=n)
    starts = [int(rng.integers(0, ds.sequences[i].frames - seg + 1)) for i in idx]
    ctx = cfg.model.context_ms * 16 // 160
    window = ctx + cfg.model.lookahead_ms * 16 // 160 + 1
    mels, meshes = [], []
    for i, t0 in zip(idx, starts):
        m = visual_to_mel(torch.arange(seg) + t0, 30, cfg.mel)
        x = padded_mel(ds.sequences[i].mel, int(m[0]), int(m[-1] - m[0]) + window, cfg.mel, ctx)
        mels.append(augment_log_mel(x, float(rng.uniform(1 - t.aug_warp, 1 + t.aug_warp)),
                                    float(rng.uniform(-t.aug_gain_db, t.aug_gain_db)), cfg.mel))
        meshes.append(ds.meshes(i, t0, t0 + seg))
    lmax = max(x.shape[0] for x in mels)
    mel = torch.stack([torch.cat([x, torch.full((lmax - x.shape[0], 80), silence_value())])
                       for x in mels])
    return mel, torch.stack(meshes)


def test_augmentation_off_gives_exactly_the_old_batch(train_ds):
    cfg = apply_overrides(tiny(), ["train.aug_wave=false"])

    sut = SegmentSampler(train_ds, cfg, 7, augment=True).batch(4)

    mel, meshes = old_batch(train_ds, cfg, 7, 4)
    assert torch.equal(sut["mel"], mel) and torch.equal(sut["meshes"], meshes)


def test_a_waveform_segment_without_effects_is_the_precomputed_mel(train_ds):
    cfg = apply_overrides(tiny(), NONE + ["train.aug_warp=0", "train.aug_gain_db=0"])
    sampler = SegmentSampler(train_ds, cfg, 1, augment=True)
    plain = SegmentSampler(train_ds, cfg, 1)
    idx, starts = [0, 1, 2], [0, 7, train_ds.sequences[2].frames - cfg.train.segment]

    sut = sampler.make(idx, starts, np.random.default_rng(1))

    want = plain.make(idx, starts)
    assert torch.equal(sut["meshes"], want["meshes"])
    assert torch.equal(sut["mel_end"], want["mel_end"])
    for k, (i, t0) in enumerate(zip(idx, starts)):
        rows = int(visual_to_mel(t0, 30, cfg.mel)) - sampler.ctx + np.arange(sut["mel"].shape[1])
        inside = (rows >= 0) & (rows < train_ds.sequences[i].mel.shape[0])
        assert torch.allclose(sut["mel"][k][inside], want["mel"][k][inside], atol=1e-4)
        # Rows whose window lies before sample 0 are silence as in the clean path.
        assert torch.equal(sut["mel"][k][rows <= -3], want["mel"][k][rows <= -3])


def test_training_batches_are_reproducible_and_differ_by_seed(train_ds):
    cfg = apply_overrides(tiny(), ALL_ON)

    a = SegmentSampler(train_ds, cfg, 3, augment=True).batch(4)
    b = SegmentSampler(train_ds, cfg, 3, augment=True).batch(4)
    c = SegmentSampler(train_ds, cfg, 4, augment=True).batch(4)

    assert torch.equal(a["mel"], b["mel"]) and torch.equal(a["meshes"], b["meshes"])
    assert not torch.equal(a["mel"], c["mel"])
    assert torch.isfinite(a["mel"]).all()


def test_default_training_sees_clean_and_augmented_segments(train_ds):
    cfg = tiny()
    sampler = SegmentSampler(train_ds, cfg, 1, augment=True)
    rng = np.random.default_rng(2)

    plans = [aug.draw_plan(rng, cfg.train) for _ in range(400)]

    clean = sum(p is None for p in plans) / len(plans)
    assert 0.15 < clean < 0.35
    assert sampler.wave and all(s.audio is not None for s in train_ds.sequences)


@pytest.fixture(scope="module")
def click_ds(tmp_path_factory, face):
    """One 4 s sequence: 1 kHz bursts at visual frames CLICKS and jawOpen = 1 exactly there."""
    from training.tests.fixture_data import write_dataset
    root = write_dataset(tmp_path_factory.mktemp("clicks") / "dataset", seed=9,
                         counts=(2, 1, 1), sentences=1, seconds=(4.0, 4.0), face=face)
    seq = root / "train" / "seq_000000"
    frames = json.loads((seq / "meta.json").read_text())["frames"]
    x = np.zeros(frames * SR // 30 + 100, np.float32)
    burst = 0.5 * np.sin(2 * np.pi * 1000 * np.arange(80) / SR)
    w = np.zeros((frames, len(face.expression_names)), np.float32)
    for f in CLICKS:
        c = f * SR // 30
        x[c - 40: c + 40] = burst
        w[f, face.expression_names.index("jawOpen")] = 1.0
    write_wav(seq / "audio.wav", x)
    w.astype("<f4").tofile(seq / "weights.f32")
    return Dataset(root, "train", tiny(), face, keep_audio=True)


CLICKS = [12, 30, 48, 66, 84, 102]


@pytest.mark.parametrize("speed", [0.9, 1.0, 1.1])
@pytest.mark.parametrize("t0", [0, 30, 60])
def test_a_sped_up_segment_keeps_audio_and_meshes_aligned(click_ds, speed, t0):
    cfg = apply_overrides(tiny(), NONE + [
        "train.aug_p_speed=1", f"train.aug_speed=[{speed}, {speed}]", "train.segment=48",
        "train.aug_warp=0", "train.aug_gain_db=0"])
    sampler = SegmentSampler(click_ds, cfg, 1, augment=True)

    sut = sampler.make([0], [t0], np.random.default_rng(1))

    # The segment's first frame u0 = round(t0 / speed) of the sped-up world, kept inside.
    frames = click_ds.sequences[0].frames
    u0 = min(round(t0 / speed), math.floor((frames - 1) / speed) - 47)
    move = (sut["meshes"][0] - sut["template"][0]).norm(dim=-1).sum(-1).numpy()   # [48]
    power = sut["mel"][0].exp().sum(-1).numpy()
    row0 = int(visual_to_mel(u0, 30, cfg.mel)) - sampler.ctx          # mel row of index 0
    checked = 0
    for f in CLICKS:
        u = f / speed - u0                  # where the click's frame lands in the segment
        if not 2 <= u <= 45:
            continue
        k = int(round(u)) - 2 + int(np.argmax(move[int(round(u)) - 2: int(round(u)) + 3]))
        assert k == pytest.approx(u, abs=0.5)
        assert move[k] > 0.4 * move.max()
        # The burst at original time f / 30 s is at f / (30 speed) s: mel frame 100 f / 30 s.
        j = 100 * f / (30 * speed) - row0
        r = int(round(j)) - 4 + int(np.argmax(power[int(round(j)) - 4: int(round(j)) + 5]))
        assert r == pytest.approx(j, abs=1.0)
        # Aligned: the mel frame the model pairs with visual frame k is the burst's.
        aligned = int(sut["mel_end"][0][k]) - (sampler.window - 1 - sampler.ctx)
        assert aligned == pytest.approx(r, abs=2.5)
        checked += 1
    assert checked >= 2


# -- evaluation never augments ----------------------------------------------------------------
def _forbid(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("augmentation called on an evaluation path")
    import training.data
    import training.train
    for mod in (training.data, training.train):
        for name in ("apply_plan", "draw_plan", "augment_log_mel"):
            if hasattr(mod, name):
                monkeypatch.setattr(mod, name, boom)


def test_validation_batches_are_never_augmented(dataset_dir, face, monkeypatch):
    from training.env import Env
    from training.train import _segment_val
    cfg = apply_overrides(tiny(), ALL_ON)
    val = Dataset(dataset_dir, "val", cfg, face)
    _forbid(monkeypatch)

    sut = SegmentSampler(val, cfg, cfg.train.seed)   # as train_segments builds it

    assert not sut.augment
    loss = lambda mel, ends, meshes, template, hard: (mel.mean(), None)   # noqa: E731
    loss.eval = loss.train = lambda: None
    assert math.isfinite(_segment_val(Env("cpu", 1), loss, sut, cfg)())


def test_train_segments_augments_the_train_split_only(dataset_dir, tmp_path, monkeypatch):
    from training import train
    made = []
    real = train.SegmentSampler

    def spy(ds, cfg, seed, rank=0, world=1, augment=False):
        made.append((ds.split, augment))
        return real(ds, cfg, seed, rank, world, augment)
    monkeypatch.setattr(train, "SegmentSampler", spy)
    cfg = apply_overrides(tiny(), ["train.step1_iters=1", "train.val_every=1",
                                   "train.ckpt_every=1", "train.val_batches=1",
                                   "train.threads=1"])

    train.train_segments("step1", cfg, str(dataset_dir), tmp_path, progress=False)

    assert sorted(made) == [("train", True), ("val", False)]


def test_evaluation_never_augments(exported, dataset_dir, monkeypatch):
    from training.eval import evaluate
    _forbid(monkeypatch)
    import training.augment as a
    for name in ("apply_plan", "draw_plan"):
        monkeypatch.setattr(a, name, lambda *x, **k: (_ for _ in ()).throw(AssertionError()))

    sut = evaluate(str(exported["float"]), str(dataset_dir / "test"), seeds=1,
                   max_sequences=1, progress=False)

    assert math.isfinite(sut["lip_error_mm"])


# -- step 2's augmented copies -------------------------------------------------------------------
def test_step2_variants_use_the_waveform_effects_and_without_them_the_mel_only_ones(train_ds):
    from training.model import MeshTalk
    from training.train import augmented_audio_codes
    model = MeshTalk(tiny())
    on = apply_overrides(tiny(), ALL_ON)
    off = apply_overrides(tiny(), ["train.aug_wave=false"])

    wave = augmented_audio_codes(model, train_ds, on, 1, progress=False)
    again = augmented_audio_codes(model, train_ds, on, 1, progress=False)
    mel_only = augmented_audio_codes(model, train_ds, off, 1, progress=False)

    t = off.train
    s = train_ds.sequences[0]
    r = np.random.default_rng([t.seed + 3, 1, 0])
    want = model.audio_codes(augment_log_mel(s.mel, float(r.uniform(1 - t.aug_warp, 1 + t.aug_warp)),
                                             float(r.uniform(-t.aug_gain_db, t.aug_gain_db))),
                             s.frames)
    assert torch.equal(mel_only[0], want)
    assert all(torch.equal(a, b) for a, b in zip(wave, again))
    assert all(a.shape == b.shape for a, b in zip(wave, mel_only))   # no speed: same frames
    assert not torch.allclose(wave[0], mel_only[0])


# -- the command line ------------------------------------------------------------------------------
@pytest.fixture()
def recordings(tmp_path):
    rng = np.random.default_rng(1)
    d = tmp_path / "rec"
    (d / "sub").mkdir(parents=True)
    x48 = np.repeat(speechlike(rng, 1.0), 3)          # 48 kHz, 1 s
    write_wav(d / "sub" / "a.wav", x48, 48000)
    raw = np.round(speechlike(rng, 1.5) * 32767).astype("<i2")
    raw.tofile(d / "b.raw")
    lst = d / "dev.tsv"
    lst.write_text("# test recordings\n\nsub/a.wav\tgo forward ten meters\nb.raw\tfront left\n")
    return lst


def test_cli_writes_degraded_wavs_and_a_list_with_the_same_transcripts(recordings, tmp_path,
                                                                       dataset_dir, capsys):
    out = tmp_path / "out"

    rc = aug.main(["--list", str(recordings), "--out", str(out), "--snr", "20", "--noise",
                   "babble", "--babble-from", str(dataset_dir / "train"), "--rt60", "0.4",
                   "--seed", "1", "--json", "--no-progress"])

    assert rc == 0
    report = json.loads(capsys.readouterr().out)
    assert report["count"] == 2
    rows = [r for r in (out / "list.tsv").read_text().splitlines() if not r.startswith("#")]
    assert rows == ["a.wav\tgo forward ten meters", "b.raw".replace(".raw", ".wav") + "\tfront left"]
    from training.mel import read_wav
    a, rate = read_wav(out / "a.wav")
    b, _ = read_wav(out / "b.wav")
    assert rate == SR and a.size == SR and b.size == int(1.5 * SR)
    assert np.max(np.abs(a)) < 1.0 and np.std(a) > 0


def test_cli_output_is_reproducible(recordings, tmp_path):
    args = ["--list", str(recordings), "--snr", "10", "--rt60", "0.3", "--no-progress"]
    assert aug.main(args + ["--out", str(tmp_path / "x")]) == 0
    assert aug.main(args + ["--out", str(tmp_path / "y")]) == 0
    assert (tmp_path / "x" / "b.wav").read_bytes() == (tmp_path / "y" / "b.wav").read_bytes()


def test_cli_fails_clearly_on_a_missing_file_or_a_bad_line(recordings, tmp_path, capsys):
    recordings.write_text("sub/a.wav\tok\nmissing.wav\tgone\n")

    rc = aug.main(["--list", str(recordings), "--out", str(tmp_path / "o"), "--no-progress"])

    err = capsys.readouterr().err
    assert rc == 1 and f"{recordings}:2" in err and "missing.wav" in err
    assert not (tmp_path / "o").exists()   # checked before anything is written
    recordings.write_text("no tab here\n")
    assert aug.main(["--list", str(recordings), "--out", str(tmp_path / "o")]) == 1
    assert f"{recordings}:1" in capsys.readouterr().err
    recordings.write_text("sub/a.wav\tx\n")
    assert aug.main(["--list", str(recordings), "--out", str(tmp_path / "o"), "--snr", "5",
                     "--noise", "babble"]) == 1
    assert "--babble-from" in capsys.readouterr().err


@pytest.mark.parametrize("override, field", [
    ("train.aug_p_noise=1.5", "aug_p_noise"), ("train.aug_snr_db=[40, 5]", "aug_snr_db"),
    ("train.aug_speed=[0, 1.1]", "aug_speed"), ("train.aug_noise_mix=[0, 0, 0]", "aug_noise_mix"),
    ("train.aug_p_telephone=0.9", "aug_p_wideband")])
def test_unusable_augmentation_settings_are_refused_by_name(train_ds, override, field):
    cfg = apply_overrides(tiny(), [override])

    with pytest.raises(ValueError, match=f"train.{field}"):
        SegmentSampler(train_ds, cfg, 1, augment=True)
    aug.check_config(tiny().train)   # the defaults are fine
