"""The FIFO streaming sampler (Algorithm 1) with temporal guidance, on a small real
(randomly initialised) denoiser."""
import dataclasses

import pytest
import torch

from core.model.denoiser import Denoiser, DenoiserConfig
from core.sampling.fifo import SamplerParams, StreamingSampler

DZ, DC, N = 8, 6, 24


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = Denoiser(DenoiserConfig(latent_dim=DZ, music_dim=DC, d_model=32, n_layers=2, n_heads=2, max_tokens=N))
    # adaLN-Zero starts with a zero output layer; perturb it so outputs depend on inputs.
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return m.eval()


def make(model, **kw):
    params = SamplerParams(**{"window": 6, "guidance": 2.0, "l_ctx": 4, "l_hist": 4, **kw})
    return StreamingSampler(model, DZ, DC, N, params, seed=3)


def one(s, c):
    """One step in steady state emits exactly one token."""
    out = s.step(c)
    assert len(out) == 1
    return out[0][1]


def music(T, seed=0):
    return torch.randn(T, 1, DC, generator=torch.Generator().manual_seed(seed))


def test_window_levels_follow_the_monotonic_schedule(model):
    s = make(model)
    for t in range(40):
        one(s, music(1)[0])
        l = s.params.window
        assert s.x.shape[1] <= N, "the buffer is bounded"
        k = s.k[0, -l:]
        # After the step the window holds 0 (emitted), 1/l, ..., (l-1)/l: the next append adds 1.
        expected = torch.arange(l, dtype=torch.float32) / l
        assert torch.allclose(k, expected, atol=1e-6)
        assert (s.k[0, :-l] == 0).all(), "history is clean"


def test_same_seed_same_stream_and_seed_matters(model):
    c = music(30)
    s1, s2 = make(model), make(model)
    out1 = torch.stack([one(s1, x) for x in c])
    out2 = torch.stack([one(s2, x) for x in c])
    assert torch.equal(out1, out2)
    s3 = StreamingSampler(model, DZ, DC, N, s1.params, seed=4)
    out3 = torch.stack([one(s3, x) for x in c])
    assert not torch.equal(out1, out3)


def test_emitted_tokens_do_not_depend_on_later_music(model):
    c1, c2 = music(40, 0), music(40, 1)
    tau = 25
    c2[:tau] = c1[:tau]
    s1, s2 = make(model), make(model)
    o1 = torch.stack([one(s1, x) for x in c1])
    o2 = torch.stack([one(s2, x) for x in c2])
    assert torch.equal(o1[:tau], o2[:tau]), "tokens emitted up to tau heard only music up to tau"
    assert not torch.equal(o1[tau:], o2[tau:]), "later music does change later tokens"


def test_zero_guidance_ignores_the_music(model):
    c1, c2 = music(20, 0), music(20, 1)
    for sampler in ("tg", "cfg"):
        s1, s2 = make(model, guidance=0.0, sampler=sampler), make(model, guidance=0.0, sampler=sampler)
        o1 = torch.stack([one(s1, x) for x in c1])
        o2 = torch.stack([one(s2, x) for x in c2])
        assert torch.allclose(o1, o2), "w = 0 keeps only the unconditional (history) branch"


def test_temporal_guidance_differs_from_cfg(model):
    c = music(20)
    a, b = make(model, sampler="tg"), make(model, sampler="cfg")
    oa = torch.stack([one(a, x) for x in c])
    ob = torch.stack([one(b, x) for x in c])
    assert not torch.allclose(oa, ob)


def test_window_change_keeps_one_token_per_music_frame(model):
    c = music(60)
    s = make(model)
    emitted = []
    per_step = []
    for i, x in enumerate(c):
        if i == 30:
            s.set_params(dataclasses.replace(s.params, window=3))
        if i == 45:
            s.set_params(dataclasses.replace(s.params, window=9))
        out = s.step(x)
        per_step.append(len(out))
        emitted += out
    idx = [i for i, _ in emitted]
    # Every music frame is emitted exactly once, in order, whatever the window did.
    assert idx == list(range(idx[0], idx[0] + len(idx)))
    assert per_step[30] == 1 + 6 - 3, "a shorter window emits the tokens it made clean at once"
    assert per_step[45:51] == [0] * 6, "a longer window stalls while latency grows"
    assert torch.isfinite(torch.stack([z for _, z in emitted])).all()
    l = s.params.window
    assert torch.allclose(s.k[0, -l:], torch.arange(l, dtype=torch.float32) / l, atol=1e-6)
    assert s.latency_frames == 9


def test_several_steps_per_token_keep_levels(model):
    s = make(model, steps=3)
    for x in music(20):
        one(s, x)
    l = s.params.window
    assert torch.allclose(s.k[0, -l:], torch.arange(l, dtype=torch.float32) / l, atol=1e-5)


def test_nan_in_the_model_rebuilds_the_window_and_goes_on(model):
    s = make(model)
    c = music(30)
    for x in c[:10]:
        one(s, x)
    real = model.velocity

    def broken(*a, **k):
        return torch.full_like(real(*a, **k), float("nan"))

    model.velocity = broken
    try:
        out = one(s, c[10])
    finally:
        del model.velocity
    assert s.nan_resets == 1 and torch.isfinite(out).all()
    for x in c[11:]:
        assert torch.isfinite(one(s, x)).all()


def test_bad_params_are_refused(model):
    with pytest.raises(ValueError, match="sampler"):
        make(model, sampler="ddim")
    with pytest.raises(ValueError, match="window"):
        make(model, window=N)


def test_batched_streams_step_together(model):
    c = music(15)
    single = make(model)
    batched = StreamingSampler(model, DZ, DC, N, single.params, batch=4, seed=3)
    o4 = torch.stack([one(batched, x.expand(4, DC)) for x in c])
    assert o4.shape == (15, 4, DZ) and torch.isfinite(o4).all()
    assert not torch.allclose(o4[:, 0], o4[:, 1]), "each stream draws its own noise"
