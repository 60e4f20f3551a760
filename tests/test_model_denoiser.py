"""Denoiser: shapes, null token, velocity consistency (x0 and v prediction), masked loss."""
import pytest
import torch

from core.model.denoiser import Denoiser, DenoiserConfig


def make(pred="x0", **kw):
    torch.manual_seed(0)
    m = Denoiser(DenoiserConfig(latent_dim=6, music_dim=5, d_model=32, n_layers=2, n_heads=2, max_tokens=12, prediction=pred, **kw))
    # adaLN-Zero starts at the identity: perturb so outputs depend on the inputs
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return m.eval()


def inputs(B=2, N=10):
    g = torch.Generator().manual_seed(1)
    return torch.randn(B, N, 6, generator=g), torch.rand(B, N, generator=g), torch.randn(B, N, 5, generator=g)


@pytest.mark.parametrize("pred", ["x0", "v", "edm"])
def test_shapes_and_velocity_consistency(pred):
    m = make(pred)
    x, k, c = inputs()
    v = m.velocity(x, k, c, torch.tensor([False, True]))
    assert v.shape == (2, 10, 6)
    out = m(x, k, c, torch.tensor([False, True]))
    if pred == "x0":
        assert torch.allclose(v, (x - out) / k.clamp(min=m.cfg.k_min)[..., None])
    elif pred == "v":
        assert torch.equal(v, out)
    # x0 = x - k v on the linear path, both parameterizations
    x0 = m.predict_x0(x, k, c, torch.tensor([False, True]))
    kk = k.clamp(min=m.cfg.k_min)[..., None] if pred == "x0" else k[..., None]
    assert torch.allclose(x0, x - kk * v, atol=1e-5)


def test_edm_preconditioning_matches_karras():
    # c_skip, c_out, c_in of EDM on x = (1-k) x0 + k eps (sigma = k/(1-k) after rescaling by 1-k)
    m = make("edm", sigma_data=0.7)
    x, k, c = inputs()
    s = 0.7
    d = s ** 2 * (1 - k) ** 2 + k ** 2
    c_skip, c_out = s ** 2 * (1 - k) / d, s * k / d.sqrt()
    out = m(x, k, c)
    assert torch.allclose(m.predict_x0(x, k, c), c_skip[..., None] * x + c_out[..., None] * out, atol=1e-6)
    # the exact velocity agrees with (x - x0_hat) / k where k is not tiny, and stays finite at k = 0
    v = m.velocity(x, k, c)
    assert torch.allclose(v, (x - m.predict_x0(x, k, c)) / k[..., None], atol=1e-4)
    k0 = torch.zeros_like(k)
    assert torch.isfinite(m.velocity(x, k0, c)).all()
    # at k = 0 the skip passes the clean input through: x0_hat = x
    assert torch.allclose(m.predict_x0(x, k0, c), x, atol=1e-6)
    with pytest.raises(ValueError, match="sigma_data"):
        Denoiser(DenoiserConfig(prediction="edm", sigma_data=0.0))


def test_null_token_ignores_music_and_masks_per_sample():
    m = make()
    x, k, c = inputs()
    null = torch.tensor([True, False])
    v1 = m.velocity(x, k, c, null)
    v2 = m.velocity(x, k, c + 5 * torch.randn_like(c), null)
    assert torch.allclose(v1[0], v2[0])  # null row: music does not matter
    assert not torch.allclose(v1[1], v2[1])
    # (B, N) mask == (B,) mask when constant over tokens
    assert torch.allclose(v1, m.velocity(x, k, c, null[:, None].expand(2, 10)))
    # no mask == all False
    assert torch.allclose(m.velocity(x, k, c), m.velocity(x, k, c, torch.zeros(2, dtype=torch.bool)))


def test_positions_are_relative_to_the_end():
    # the newest token always gets the same position embedding: a buffer of N and the last
    # N of a longer buffer differ only through attention to the extra tokens
    m = make()
    assert torch.allclose(m.pos[:3].flip(0), m.pos[:12].flip(0)[-3:])
    x, k, c = inputs(N=13)
    with pytest.raises(ValueError, match="max_tokens"):
        m.velocity(x, k, c)


def test_masked_loss_ignores_clean_tokens():
    m = make()
    x0, k, c = inputs()
    k[:, :4] = 0.0
    g = lambda: torch.Generator().manual_seed(5)  # noqa: E731
    null = torch.zeros(2, dtype=torch.bool)
    l1, _ = m.loss(x0, c, k, g(), null)
    x0b = x0.clone()
    x0b[:, :4] += 0.0  # clean tokens still shape context; changing their TARGET must not matter:
    # compare against a manual loss over k>0 tokens only
    eps = torch.randn(x0.shape, generator=g())
    x = (1 - k[..., None]) * x0 + k[..., None] * eps
    v = m.velocity(x, k, c, null)
    manual = ((v - (eps - x0)) ** 2).mean(-1)[:, 4:].mean()
    assert torch.allclose(l1, manual, atol=1e-6)
    # gradient of the loss wrt the output at clean tokens is zero
    k2 = torch.zeros_like(k)
    l0, logs = m.loss(x0, c, k2, g(), null)
    assert l0.item() == 0.0 and logs["frac_active"] == 0.0


def test_bad_prediction():
    with pytest.raises(ValueError, match="prediction"):
        Denoiser(DenoiserConfig(prediction="eps"))


def test_the_frozen_inference_graph_matches_eager_and_is_dropped_when_weights_change():
    m = make("x0", mlp_act="silu").eval()
    for p in m.parameters():
        p.data += 0.05 * torch.randn_like(p)
    N = m.cfg.max_tokens
    x, k, c = torch.randn(2, N, 6), torch.rand(2, N), torch.randn(2, N, 5)
    null = torch.tensor([True, False])
    with torch.no_grad():
        assert m._frozen is None and torch.equal(m.fast_velocity(x, k, c, null), m.velocity(x, k, c, null))
        m.warm_up(2)  # the velocity of 2 rows, and the TG and CFG steps of one stream
        assert len(m._frozen) == 3
        assert torch.allclose(m.fast_velocity(x, k, c, null), m.velocity(x, k, c, null), atol=1e-6)
        short = m.fast_velocity(x[:, 1:], k[:, 1:], c[:, 1:], null)  # a shorter buffer runs eager
        assert torch.equal(short, m.velocity(x[:, 1:], k[:, 1:], c[:, 1:], null)) and len(m._frozen) == 3
        other = make("x0", mlp_act="silu").eval()
        m.load_state_dict(other.state_dict())  # new weights: the old graph must not be used
        assert m._frozen is None
        assert torch.equal(m.fast_velocity(x, k, c, null), other.velocity(x, k, c, null))


def test_the_frozen_guided_step_matches_the_eager_guided_step():
    from core.sampling.guidance import guided_euler_step

    m = make("x0", mlp_act="silu").eval()
    for p in m.parameters():
        p.data += 0.05 * torch.randn_like(p)
    N = m.cfg.max_tokens
    g = torch.Generator().manual_seed(3)
    x, c, eps2 = torch.randn(1, N, 6, generator=g), torch.randn(1, N, 5, generator=g), torch.randn(1, N, 6, generator=g)
    k = torch.cat([torch.zeros(1, N - 4), torch.arange(1, 5)[None] / 4.0], 1)  # history, then a window of 4
    k_hist = torch.linspace(1.0, 0.0, N)
    w, dt = torch.tensor(2.5), torch.tensor(0.25)
    with torch.no_grad():
        m.warm_up(2)
        for tg in (True, False):
            xf, kf = m.fast_guided_step(x, k, c, eps2, k_hist, w, dt, tg)
            xe, ke = guided_euler_step(m.velocity, x, k, c, eps2, k_hist, w, dt, tg)
            assert torch.equal(kf, ke) and torch.allclose(xf, xe, atol=1e-5)
            assert torch.equal(kf[0, -4:], torch.tensor([0.0, 0.25, 0.5, 0.75]))  # the oldest reaches exactly 0
            assert torch.equal(xf[:, : N - 4], x[:, : N - 4])  # clean history is not moved
        # TG re-noises the history for the conditional branch only: it changes the step, CFG ignores eps2
        a = m.fast_guided_step(x, k, c, eps2, k_hist, w, dt, True)[0]
        b = m.fast_guided_step(x, k, c, -eps2, k_hist, w, dt, True)[0]
        assert not torch.allclose(a, b)
        a = m.fast_guided_step(x, k, c, eps2, k_hist, w, dt, False)[0]
        b = m.fast_guided_step(x, k, c, -eps2, k_hist, w, dt, False)[0]
        assert torch.equal(a, b)


def test_intensity_conditioning_starts_as_the_plain_model_and_its_predictor_is_causal():
    # e_in is zero-initialized: an intensity model loaded from a plain one gives its outputs
    plain = make()
    torch.manual_seed(0)
    m = Denoiser(DenoiserConfig(**{**plain.cfg.__dict__, "intensity": True, "intensity_pool": 3})).eval()
    missing, unexpected = m.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and all(n.startswith(("e_in", "intensity_")) for n in missing)
    x, k, c = inputs()
    assert torch.allclose(m.velocity(x, k, c), plain.velocity(x, k, c))
    with torch.no_grad():
        m.e_in.weight.normal_()
        m.intensity_w.normal_()
        m.intensity_b.fill_(3.0)
    e = torch.rand(2, 10)
    assert not torch.allclose(m.velocity(x, k, c, intensity=e), m.velocity(x, k, c, intensity=e + 1))
    # the predictor: token t sees the music of tokens t-2..t only (pool 3), never later ones
    c2 = c.clone()
    c2[:, 6:] += 10.0
    p1, p2 = m.predict_intensity(c), m.predict_intensity(c2)
    assert torch.allclose(p1[:, :6], p2[:, :6]) and not torch.allclose(p1[:, 6:], p2[:, 6:])
    c3 = c.clone()
    c3[:, :3] -= 10.0  # older than token 5's pool
    assert torch.allclose(m.predict_intensity(c3)[:, 5:], p1[:, 5:])
    assert (p1 >= 0).all()
    # dropping the condition drops e_t with the music
    null = torch.ones(2, dtype=torch.bool)
    assert torch.allclose(m.velocity(x, k, c, null, intensity=e), m.velocity(x, k, c, null, intensity=e + 1))
    plain_m = make()
    with pytest.raises(ValueError, match="not intensity-conditioned"):
        from core.model.denoiser import fit_intensity

        fit_intensity(plain_m, [c[0].numpy()], [e[0].numpy()])


def test_fit_intensity_recovers_a_linear_map_of_the_pooled_music():
    import numpy as np

    from core.model.denoiser import fit_intensity

    torch.manual_seed(0)
    m = Denoiser(DenoiserConfig(latent_dim=6, music_dim=5, d_model=32, n_layers=1, n_heads=2, max_tokens=12,
                                intensity=True, intensity_pool=4))
    rng = np.random.default_rng(0)
    music = [rng.normal(size=(300, 5)).astype(np.float32) for _ in range(3)]
    w_true = np.array([0.3, -0.2, 0.0, 0.1, 0.05])
    target = []
    for c in music:
        pooled = m.pooled_music(torch.from_numpy(c)).numpy()
        target.append((pooled @ w_true + 1.0).astype(np.float32))  # positive: no clipping
    fit = fit_intensity(m, music, target, ridge=1e-6)
    assert fit["r2"] > 0.999
    assert torch.allclose(m.intensity_w, torch.tensor(w_true, dtype=torch.float32), atol=1e-3)
    assert abs(float(m.intensity_b) - 1.0) < 1e-3
    assert abs(float(m.intensity_mean) - fit["mean_mps"]) < 1e-6


def test_ar1_noise_is_unit_variance_with_the_asked_correlation_and_continues_a_sequence():
    from core.model.denoiser import ar1_noise

    g = torch.Generator().manual_seed(0)
    e = ar1_noise((4000, 30, 4), 0.9, g)
    assert e.var().item() == pytest.approx(1.0, abs=0.03)
    for lag in (1, 3, 8):
        assert (e[:, lag:] * e[:, :-lag]).mean().item() == pytest.approx(0.9 ** lag, abs=0.03), lag
    prev = torch.randn(4000, 4, generator=g)
    nxt = ar1_noise((4000, 2, 4), 0.9, g, prev=prev)  # continues prev across the seam
    assert (nxt[:, 0] * prev).mean().item() == pytest.approx(0.9, abs=0.03)
    assert (nxt[:, 1] * prev).mean().item() == pytest.approx(0.81, abs=0.03)
    assert nxt.var().item() == pytest.approx(1.0, abs=0.03)
    a, b = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    assert torch.equal(ar1_noise((2, 3, 4), 0.0, a), torch.randn((2, 3, 4), generator=b))  # rho 0: plain randn
    with pytest.raises(ValueError, match="noise_rho"):
        ar1_noise((1, 2, 3), 1.0)
