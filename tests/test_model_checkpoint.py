"""Checkpoints: round trip, mismatched config, truncated file, bundle loading."""
import json

import numpy as np
import pytest
import torch

from core.model.bundle import load_bundle
from core.model.checkpoint import CheckpointError, load_module, save_module, save_tensors
from core.model.denoiser import Denoiser, DenoiserConfig
from core.model.vae import MotionVAE, VAEConfig
from core.motion.normalize import Normalizer

VCFG = VAEConfig(latent_dim=8, channels=16, enc_layers=1, dec_dilations=(1, 2))
DCFG = DenoiserConfig(latent_dim=8, music_dim=4, d_model=16, n_layers=1, n_heads=2, max_tokens=8, music_encoder="librosa")


def test_round_trip(tmp_path):
    torch.manual_seed(0)
    vae = MotionVAE(VCFG)
    stem = save_module(tmp_path / "vae", vae, "vae")
    meta = json.loads((tmp_path / "vae.json").read_text())
    assert meta["kind"] == "vae" and meta["version"] == 1 and meta["config"]["dec_dilations"] == [1, 2]
    vae2 = load_module(stem, kind="vae")
    assert vae2.cfg == VCFG  # tuples restored
    for (k, a), b in zip(vae.state_dict().items(), vae2.state_dict().values()):
        assert torch.equal(a, b), k


def test_mismatched_config_names_the_tensor(tmp_path):
    save_module(tmp_path / "df", Denoiser(DCFG), "denoiser")
    meta = json.loads((tmp_path / "df.json").read_text())
    meta["config"]["d_model"] = 24
    (tmp_path / "df.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match=r"tensor '.*' has shape .* config builds"):
        load_module(tmp_path / "df")
    with pytest.raises(CheckpointError, match="kind is 'denoiser'"):
        load_module(tmp_path / "df", kind="vae")


def test_truncated_file_names_the_file(tmp_path):
    save_module(tmp_path / "vae", MotionVAE(VCFG), "vae")
    f = tmp_path / "vae.safetensors"
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    with pytest.raises(CheckpointError, match=r"vae\.safetensors.*truncated"):
        load_module(tmp_path / "vae")
    (tmp_path / "vae.json").unlink()
    with pytest.raises(CheckpointError, match=r"vae\.json: no such"):
        load_module(tmp_path / "vae")


def test_bundle(tmp_path):
    save_module(tmp_path / "vae", MotionVAE(VCFG), "vae")
    Normalizer(np.zeros(272, np.float32), np.ones(272, np.float32)).save(tmp_path / "feature_norm.safetensors")
    save_tensors(tmp_path / "latent_norm.safetensors", {"mean": torch.zeros(8), "std": torch.full((8,), 2.0)})
    save_module(tmp_path / "df_librosa", Denoiser(DCFG), "denoiser")
    b = load_bundle(tmp_path)
    assert list(b.denoisers) == ["librosa"] and b.denoisers["librosa"].cfg.music_dim == 4
    assert b.latent_std.shape == (8,) and b.normalizer.mean.shape == (272,)
    z = torch.randn(1, 5, 8)
    assert torch.allclose(b.decode_latent(z), b.vae.decode(z * 2.0))
    with pytest.raises(FileNotFoundError, match="no such checkpoint directory"):
        load_bundle(tmp_path / "nope")
