"""How sadrl compiles its numerical cores (the env step, the shield's mask, the pilot).

``torch.compile`` at fixed shapes (``dynamic=False``: one compilation per batch size), with
inductor's CPU code as scalar loops rather than vectorised ones. The cores are gathers, selects
and short arithmetic on a few dozen values per sub-env: on a 2-core AVX-512 machine inductor's
vectorised loops ran the env step 1.6 to 1.8 times slower at 4,096 sub-envs, no faster at 256,
and took 1.6 times as long to compile (docs/PERFORMANCE.md).

Inductor reads this choice for the whole process, and keeps what it first found about the
machine's vector instructions, so :func:`compile_core` makes it once and only while it is still
consistent: it sets ``torch._inductor.config.cpp.vec_isa_ok = False`` where neither the
environment variable ``TORCHINDUCTOR_VEC_ISA_OK`` nor the config has chosen and nothing in the
process has compiled CPU code yet. Otherwise it leaves inductor as it is
(``TORCHINDUCTOR_VEC_ISA_OK=1`` keeps vectorised kernels, as torch documents it). CUDA kernels
are not affected.
"""

from __future__ import annotations

import os
from typing import Callable

import torch

__all__ = ["compile_core", "scalar_cpu_kernels"]


def compile_core(fn: Callable, **options) -> Callable:
    """``torch.compile(fn, dynamic=False)`` with inductor ``options``, after :func:`scalar_cpu_kernels`."""
    scalar_cpu_kernels()
    return torch.compile(fn, dynamic=False, options=options or None)


def scalar_cpu_kernels() -> bool:
    """Switch inductor's CPU vectorisation off for the process where that is still consistent
    (see the module); whether it is off now."""
    import torch._inductor.config as inductor_config
    from torch._inductor import cpu_vec_isa

    if os.environ.get("TORCHINDUCTOR_VEC_ISA_OK") is None and inductor_config.cpp.vec_isa_ok is None:
        try:  # inductor caches the vector instructions it found at its first CPU compilation
            untouched = cpu_vec_isa.valid_vec_isa_list.cache_info().currsize == 0
        except AttributeError:  # another torch: leave it
            untouched = False
        if untouched:
            inductor_config.cpp.vec_isa_ok = False
    return inductor_config.cpp.vec_isa_ok is False
