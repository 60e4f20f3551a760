"""Models: motion VAE (causal decoder), diffusion-forcing denoiser, schedules, AR baseline,
checkpoints (safetensors + JSON) and the checkpoint bundle the sampler loads."""
from core.model.denoiser import Denoiser, DenoiserConfig
from core.model.schedules import ScheduleConfig, hist_schedule, mono_schedule, random_schedule, sample_hybrid_schedule, trap_schedule
from core.model.vae import MotionVAE, VAEConfig

__all__ = ["Denoiser", "DenoiserConfig", "MotionVAE", "VAEConfig", "ScheduleConfig", "mono_schedule", "hist_schedule",
           "trap_schedule", "random_schedule", "sample_hybrid_schedule"]
