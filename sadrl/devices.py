"""Which torch device a command was asked for, and whether this machine has it."""

from __future__ import annotations

import torch

__all__ = ["available_device"]


def available_device(text: str | torch.device) -> torch.device:
    """``torch.device(text)``, checked against this machine.

    Raises:
        ValueError: not a device name, or a CUDA device this machine (or this torch build) lacks;
            the message names the device and why.
    """
    try:
        device = torch.device(text)
    except (RuntimeError, TypeError):
        raise ValueError(f"not a torch device: {text!r} (e.g. cpu, cuda, cuda:1)") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"{device}: CUDA is not available "
                         f"({'no GPU found' if torch.version.cuda else 'this torch build has no CUDA'})")
    if device.type == "cuda" and device.index is not None and device.index >= torch.cuda.device_count():
        raise ValueError(f"{device}: there are {torch.cuda.device_count()} CUDA devices")
    return device
