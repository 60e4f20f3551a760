"""Streaming inference: the FIFO sampler of the paper's Algorithm 1, with temporal guidance."""
from core.sampling.fifo import SamplerParams, StreamingSampler

__all__ = ["SamplerParams", "StreamingSampler"]
