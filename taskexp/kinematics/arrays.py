"""NumPy / torch dispatch for kinematics code that accepts either, without importing torch."""

from __future__ import annotations

from typing import Any

import numpy as np


def is_torch(array: Any) -> bool:
    """Whether ``array`` is a torch tensor (checked by type, so torch need not be imported)."""
    return type(array).__module__.startswith("torch")


def array_namespace(array: Any):
    """The module whose functions apply to ``array``: ``torch`` for a tensor, else ``numpy``."""
    if is_torch(array):
        import torch

        return torch
    return np
