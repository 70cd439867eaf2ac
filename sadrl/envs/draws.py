"""The sub-environments' scenario draws: counter-based, so that a draw depends only on its seed and episode."""

from __future__ import annotations

from torch import Tensor

__all__ = ["hash32", "scenario_draw"]


def hash32(x: Tensor) -> Tensor:
    """A 32-bit integer hash (lowbias32) on int64 tensors holding values in [0, 2^32)."""
    m = 0xFFFFFFFF
    x = x & m
    x = x ^ (x >> 16)
    x = (x * 0x7FEB352D) & m
    x = x ^ (x >> 15)
    x = (x * 0x846CA68B) & m
    return x ^ (x >> 16)


def scenario_draw(seeds: Tensor, episodes: Tensor, num_scenarios: int) -> Tensor:
    """The scenario of episode ``episodes[i]`` of the sub-env seeded ``seeds[i]``, in ``[0, num_scenarios)``."""
    return hash32(hash32(seeds) ^ hash32(episodes + 0x5BD1E995)) % num_scenarios
