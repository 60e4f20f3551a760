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
    assert set(logs) == {"rec", "vel", "kl"} and torch.isfinite(loss)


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
