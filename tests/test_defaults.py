"""The configuration defaults are the shipped model: building a config with no arguments gives
what ``assets/checkpoints/default/*.json`` say, and the shipped recipe changes nothing but
what it names."""
import dataclasses
import json
from pathlib import Path

import pytest

from core.audio.vqpae import VQPAEConfig
from core.model.ar_baseline import ARConfig
from core.model.checkpoint import config_from_dict
from core.model.denoiser import DenoiserConfig
from core.model.vae import VAEConfig

CKPT = Path(__file__).resolve().parents[1] / "assets" / "checkpoints" / "default"

# (file, config class, fields in which the shipped file may differ from the defaults)
SHIPPED = [
    ("vae.json", VAEConfig, {}),
    ("df_vqpae.json", DenoiserConfig, {}),
    ("df_librosa.json", DenoiserConfig, {"music_encoder": "librosa", "music_dim": 38, "prediction": "x0"}),
    ("ar.json", ARConfig, {}),
    ("music.json", VQPAEConfig, {}),
]


def _load(name: str, cls: type):
    meta = json.loads((CKPT / name).read_text())
    return VQPAEConfig.from_dict(meta["config"]) if cls is VQPAEConfig else config_from_dict(cls, meta["config"])


@pytest.mark.parametrize("name,cls,differs", SHIPPED, ids=[s[0] for s in SHIPPED])
def test_a_shipped_config_is_the_defaults_but_for_named_fields(name, cls, differs):
    if not (CKPT / name).exists():
        pytest.skip(f"{CKPT / name} is absent")
    shipped = dataclasses.asdict(_load(name, cls))
    default = dataclasses.asdict(cls())
    diff = {k: shipped[k] for k in shipped if shipped[k] != default[k]}
    assert diff == differs


def test_the_shipped_recipe_is_the_defaults():
    from core.train.music import PRESETS as MUSIC_PRESETS
    from core.train.train import PRESETS

    p = PRESETS["default"]
    assert p.vae == VAEConfig() and p.df == DenoiserConfig() and p.ar == ARConfig()
    assert p.df_prediction == {"librosa": "x0"}
    assert MUSIC_PRESETS["default"]["model"] == {}
    # df_vqpae.json records the schedule it was trained with: the default ScheduleConfig
    from core.model.schedules import ScheduleConfig

    sched = json.loads((CKPT / "df_vqpae.json").read_text())["schedule"]
    assert config_from_dict(ScheduleConfig, sched) == p.schedule == ScheduleConfig()


def test_the_shipped_rollout_fine_tune_is_the_default_rollout_config():
    from core.train.rollout import RolloutConfig
    from core.train.train import PRESETS

    meta = json.loads((CKPT / "df_vqpae.json").read_text())
    assert config_from_dict(RolloutConfig, meta["rollout"]) == RolloutConfig() == PRESETS["default"].rollout
