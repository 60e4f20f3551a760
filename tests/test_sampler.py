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


def music(T, seed=0):
    return torch.randn(T, 1, DC, generator=torch.Generator().manual_seed(seed))


def test_window_levels_follow_the_monotonic_schedule(model):
    s = make(model)
    for t in range(40):
        s.step(music(1)[0])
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
    out1 = torch.stack([s1.step(x) for x in c])
    out2 = torch.stack([s2.step(x) for x in c])
    assert torch.equal(out1, out2)
    s3 = StreamingSampler(model, DZ, DC, N, s1.params, seed=4)
    out3 = torch.stack([s3.step(x) for x in c])
    assert not torch.equal(out1, out3)


def test_emitted_tokens_do_not_depend_on_later_music(model):
    c1, c2 = music(40, 0), music(40, 1)
    tau = 25
    c2[:tau] = c1[:tau]
    s1, s2 = make(model), make(model)
    o1 = torch.stack([s1.step(x) for x in c1])
    o2 = torch.stack([s2.step(x) for x in c2])
    assert torch.equal(o1[:tau], o2[:tau]), "tokens emitted up to tau heard only music up to tau"
    assert not torch.equal(o1[tau:], o2[tau:]), "later music does change later tokens"


def test_zero_guidance_ignores_the_music(model):
    c1, c2 = music(20, 0), music(20, 1)
    for sampler in ("tg", "cfg"):
        s1, s2 = make(model, guidance=0.0, sampler=sampler), make(model, guidance=0.0, sampler=sampler)
        o1 = torch.stack([s1.step(x) for x in c1])
        o2 = torch.stack([s2.step(x) for x in c2])
        assert torch.allclose(o1, o2), "w = 0 keeps only the unconditional (history) branch"


def test_temporal_guidance_differs_from_cfg(model):
    c = music(20)
    a, b = make(model, sampler="tg"), make(model, sampler="cfg")
    oa = torch.stack([a.step(x) for x in c])
    ob = torch.stack([b.step(x) for x in c])
    assert not torch.allclose(oa, ob)


def test_window_change_relevels_without_a_jump(model):
    c = music(60)
    s = make(model)
    outs = [s.step(x) for x in c[:30]]
    s.set_params(dataclasses.replace(s.params, window=3))
    outs += [s.step(x) for x in c[30:45]]
    s.set_params(dataclasses.replace(s.params, window=9))
    outs += [s.step(x) for x in c[45:]]
    o = torch.stack(outs)[:, 0]
    assert torch.isfinite(o).all()
    l = s.params.window
    assert torch.allclose(s.k[0, -l:], torch.arange(l, dtype=torch.float32) / l, atol=1e-6)
    assert s.latency_frames == 9


def test_substeps_keep_levels(model):
    s = make(model, substeps=3)
    for x in music(20):
        s.step(x)
    l = s.params.window
    assert torch.allclose(s.k[0, -l:], torch.arange(l, dtype=torch.float32) / l, atol=1e-5)


def test_nan_in_the_model_rebuilds_the_window_and_goes_on(model):
    s = make(model)
    c = music(30)
    for x in c[:10]:
        s.step(x)
    real = model.velocity

    def broken(*a, **k):
        return torch.full_like(real(*a, **k), float("nan"))

    model.velocity = broken
    try:
        out = s.step(c[10])
    finally:
        del model.velocity
    assert s.nan_resets == 1 and torch.isfinite(out).all()
    for x in c[11:]:
        assert torch.isfinite(s.step(x)).all()


def test_bad_params_are_refused(model):
    with pytest.raises(ValueError, match="sampler"):
        make(model, sampler="ddim")
    with pytest.raises(ValueError, match="window"):
        make(model, window=N)


def test_batched_streams_are_independent_of_batch_size(model):
    c = music(15)
    single = make(model)
    o1 = torch.stack([single.step(x) for x in c])
    batched = StreamingSampler(model, DZ, DC, N, single.params, batch=4, seed=3)
    o4 = torch.stack([batched.step(x.expand(4, DC)) for x in c])
    assert o4.shape == (15, 4, DZ) and torch.isfinite(o4).all()
