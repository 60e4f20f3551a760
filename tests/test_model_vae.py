"""Motion VAE: shapes, causal decoder, streaming decode == offline decode."""
import torch

from core.model.vae import MotionVAE, VAEConfig

CFG = VAEConfig(latent_dim=8, channels=32, enc_layers=2, dec_dilations=(1, 2, 4))


def test_shapes_and_loss():
    torch.manual_seed(0)
    vae = MotionVAE(CFG)
    m = torch.randn(2, 20, 272)
    mu, logvar = vae.encode(m)
    assert mu.shape == (2, 20, 8) and logvar.shape == (2, 20, 8)
    assert vae.decode(mu).shape == (2, 20, 272)
    loss, logs = vae.loss(m, torch.Generator().manual_seed(0))
    loss.backward()
    assert set(logs) == {"rec", "vel", "acc", "kl"} and torch.isfinite(loss)


def test_decoder_is_causal():
    torch.manual_seed(0)
    vae = MotionVAE(CFG).eval()
    z = torch.randn(1, 30, 8)
    z2 = z.clone()
    z2[:, 17:] = torch.randn(1, 13, 8) * 3
    a, b = vae.decode(z), vae.decode(z2)
    assert torch.equal(a[:, :17], b[:, :17])
    assert not torch.allclose(a[:, 17:], b[:, 17:])


def test_decode_step_matches_decode():
    torch.manual_seed(0)
    vae = MotionVAE(CFG).eval()
    z = torch.randn(3, 40, 8)
    with torch.no_grad():
        full = vae.decode(z)
        state = vae.init_decode_state(3)
        sizes = [s.shape for s in state]
        steps = []
        for t in range(40):
            m, state = vae.decode_step(z[:, t], state)
            steps.append(m)
            assert [s.shape for s in state] == sizes  # bounded state
    assert (torch.stack(steps, 1) - full).abs().max() <= 1e-5
    assert sum(s.shape[1] for s in state) == CFG.receptive_field - 1


def test_the_numpy_streaming_decoder_matches_the_network():
    import numpy as np

    from core.model.vae import NumpyStreamingDecoder

    torch.manual_seed(0)
    vae = MotionVAE(CFG).eval()
    for p in vae.parameters():  # non-trivial weights (the default init zeroes nothing here, but be sure)
        p.data += 0.05 * torch.randn_like(p)
    z = torch.randn(2, 25, 8)
    with torch.no_grad():
        ref = vae.decode(z).numpy()
    dec = NumpyStreamingDecoder(vae, batch=2)
    out = np.stack([dec.step(z[:, t].numpy()) for t in range(25)], 1)
    assert np.abs(out - ref).max() < 1e-4 * max(1.0, np.abs(ref).max())
    dec.reset(2)  # a reset stream starts again from zero history
    assert np.allclose(dec.step(z[:, 0].numpy()), out[:, 0], atol=1e-6)


def test_root_and_acceleration_weights_enter_the_loss():
    from dataclasses import replace

    torch.manual_seed(0)
    m = torch.randn(2, 12, 272)
    base = MotionVAE(replace(CFG, w_root=1.0, w_acc=0.0))
    heavy = MotionVAE(replace(CFG, w_root=10.0, w_acc=1.0))
    heavy.load_state_dict(base.state_dict())
    g = lambda: torch.Generator().manual_seed(1)  # noqa: E731
    lb, logs_b = base.loss(m, g())
    lh, logs_h = heavy.loss(m, g())
    assert logs_h["rec"] != logs_b["rec"]  # the root channels weigh more
    assert lh > lb and logs_h["acc"] > 0
