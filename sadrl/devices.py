"""Which torch device a command was asked for, and whether this machine has it."""

from __future__ import annotations

import torch

__all__ = ["is_device_name", "available_device"]


def is_device_name(text: str) -> bool:
    """Whether ``text`` names a torch device (``cpu``, ``cuda``, ``cuda:1``, ...), present or not."""
    try:
        torch.device(text)
    except (RuntimeError, TypeError, ValueError):
        return False
    return True


def available_device(text: str | torch.device) -> torch.device:
    """``torch.device(text)``, checked against this machine.

    Raises:
        ValueError: not a device name, or a CUDA device this machine (or this torch build) lacks;
            the message names the device and why.
    """
    if not is_device_name(text):
        raise ValueError(f"not a torch device: {text!r} (e.g. cpu, cuda, cuda:1)")
    device = torch.device(text)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"{device}: CUDA is not available "
                         f"({'no GPU found' if torch.version.cuda else 'this torch build has no CUDA'})")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"{device}: there are {torch.cuda.device_count()} CUDA devices")
    return device
