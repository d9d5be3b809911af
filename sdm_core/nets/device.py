"""Where tensors live: the one place that decides it. A network's device is that of its parameters;
inputs go to it with :func:`to_model`, results come back to numpy with :func:`to_numpy` (from any
device). Training, encoding and decoding all go through these two."""

from __future__ import annotations

import numpy as np
import torch

__all__ = ["device_of", "to_model", "to_numpy", "checked_device"]


def device_of(module: torch.nn.Module) -> torch.device:
    """The device of `module`'s parameters (CPU for a module without any)."""
    for parameter in module.parameters():
        return parameter.device
    return torch.device("cpu")


def to_model(array, module: torch.nn.Module, dtype=torch.float32) -> torch.Tensor:
    """`array` (numpy or a tensor on any device) as a tensor on `module`'s device."""
    return torch.as_tensor(np.asarray(array) if not isinstance(array, torch.Tensor) else array,
                           dtype=dtype).to(device_of(module))


def to_numpy(tensor: torch.Tensor) -> np.ndarray:
    """A tensor from any device as a numpy array (detached)."""
    return tensor.detach().cpu().numpy()


def checked_device(name: str) -> torch.device:
    """`name` as a torch device this machine has, else an InvalidInputError saying what it has."""
    from ..exceptions import InvalidInputError

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise InvalidInputError(f"`device` must be cpu, cuda or cuda:N; got {name!r}") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise InvalidInputError(f"device {name!r} was asked for but no CUDA device is available; use cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise InvalidInputError(f"device {name!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif device.type not in ("cpu", "meta"):
        raise InvalidInputError(f"`device` must be cpu, cuda or cuda:N; got {name!r}")
    return device
