"""How sadrl compiles its numerical cores (the env step, the shield's mask, the pilot).

``torch.compile`` at fixed shapes (``dynamic=False``: one compilation per batch size). The env
step's core is compiled with inductor's CPU code as scalar loops (``vectorize=False``: the
compilation's own ``cpp.simdlen`` set to 1, nothing else in the process changes). The core is
gathers from the bank and the traffic index, selects and short arithmetic on a few dozen values
per sub-env: on a 2-core AVX-512 machine inductor's vectorised loops took about a third longer
over it at 4,096 sub-envs (7.3 against 5.5 ms a step). The shield's mask, computed with the batch
as its innermost dimension, is faster vectorised and keeps inductor's default, as does the pilot.
Figures: docs/PERFORMANCE.md. CUDA kernels are not affected.
"""

from __future__ import annotations

from typing import Callable

import torch

__all__ = ["compile_core"]


def compile_core(fn: Callable, vectorize: bool = True, **options) -> Callable:
    """``torch.compile(fn, dynamic=False)`` with inductor ``options``; ``vectorize=False``: scalar CPU loops."""
    if not vectorize:
        options = {**options, "cpp.simdlen": 1}  # no vector width matches: inductor writes scalar loops
    return torch.compile(fn, dynamic=False, options=options or None)
