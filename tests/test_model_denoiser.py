"""Denoiser: shapes, null token, velocity consistency (x0 and v prediction), masked loss,
the frozen inference graphs, and loading the configs of older checkpoints."""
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


@pytest.mark.parametrize("pred", ["x0", "v"])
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
    from core.model.guidance import guided_euler_step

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


def test_a_config_with_the_fields_of_retired_experiments_loads_at_their_shipped_values_only():
    from core.model.checkpoint import CheckpointError, config_from_dict

    d = {"latent_dim": 6, "music_dim": 5, "prediction": "v", "sigma_data": 0.7, "intensity": False,
         "intensity_pool": 3, "noise_rho": 0.0, "frames_per_token": 1}
    assert config_from_dict(DenoiserConfig, d) == DenoiserConfig(latent_dim=6, music_dim=5)
    for key, used in (("intensity", True), ("noise_rho", 0.5), ("frames_per_token", 4)):
        with pytest.raises(CheckpointError, match=f"{key}=.*did not ship"):
            config_from_dict(DenoiserConfig, {**d, key: used})
    with pytest.raises(ValueError, match="'edm' was an experiment"):
        Denoiser(config_from_dict(DenoiserConfig, {**d, "prediction": "edm"}))


def test_the_model_and_its_fast_path_never_import_the_sampler():
    """Arrows one way: core.sampling imports core.model, never the reverse (the traced guided
    step lives in core.model.guidance)."""
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys, torch\n"
            "from core.model.bundle import load_bundle\n"
            "from core.model.denoiser import Denoiser, DenoiserConfig\n"
            "m = Denoiser(DenoiserConfig(latent_dim=4, music_dim=3, d_model=16, n_layers=1, n_heads=2, max_tokens=6)).eval()\n"
            "m.warm_up(2)\n"
            "bad = sorted(n for n in sys.modules if n.startswith(('core.sampling', 'core.engine', 'core.train', 'core.eval')))\n"
            "assert not bad, bad\n")
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True,
                       env={**__import__("os").environ, "PYTHONPATH": str(root)})
    assert r.returncode == 0, r.stderr[-2000:]
