"""How sadrl compiles its numerical cores (the env step, the shield's mask, the pilot).

``torch.compile`` at fixed shapes (``dynamic=False``: one compilation per batch size). The env
step's core is compiled with inductor's CPU code as scalar loops (``vectorize=False``: the
compilation's own ``cpp.simdlen`` set to 1, nothing else in the process changes). The core is
gathers from the bank and the traffic index, selects and short arithmetic on a few dozen values
per sub-env: on a 2-core AVX-512 machine inductor's vectorised loops took about a third longer
over it at 4,096 sub-envs (7.3 against 5.5 ms a step). The shield's mask, computed with the batch
as its innermost dimension, is faster vectorised and keeps inductor's default, as does the pilot.

Inductor checks in every process which of the vector instruction sets the CPU lists its compiler
can build and load (a test library per set, each loaded by a fresh Python: about a second per
process here, even where every kernel comes from the compile cache). Where that check passed for
every listed set once, a record beside the compile cache (``TORCHINDUCTOR_CACHE_DIR``) says so for
this torch, compiler and CPU, and the cores are compiled with ``cpp.vec_isa_ok`` set, which skips
the check; where it failed for any set, nothing is recorded and inductor checks as usual. A
``cpp.vec_isa_ok`` the user set (``TORCHINDUCTOR_VEC_ISA_OK``) is left alone. Figures:
docs/PERFORMANCE.md. CUDA kernels are not affected.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import shutil
from pathlib import Path
from typing import Callable

import torch

from sadrl.io import atomic_write_text

__all__ = ["compile_core", "vector_isa_checked"]


def compile_core(fn: Callable, vectorize: bool = True, **options) -> Callable:
    """``torch.compile(fn, dynamic=False)`` with inductor ``options``; ``vectorize=False``: scalar CPU loops."""
    if not vectorize:
        options = {**options, "cpp.simdlen": 1}  # no vector width matches: inductor writes scalar loops
    if torch._inductor.config.cpp.vec_isa_ok is None and vector_isa_checked():
        options = {"cpp.vec_isa_ok": True, **options}
    return torch.compile(fn, dynamic=False, options=options or None)


def _isa_record() -> tuple[Path, list[str]] | None:
    """Where this machine's record of the check is, and the vector sets the CPU lists (None: none listed)."""
    from torch._inductor import cpu_vec_isa
    from torch._inductor.cpp_builder import get_cpp_compiler
    from torch._inductor.runtime.cache_dir_utils import cache_dir

    if platform.machine() not in ("x86_64", "AMD64"):
        return None
    flags = cpu_vec_isa.x86_isa_checker()
    listed = [str(isa) for isa in cpu_vec_isa.supported_vec_isa_list if all(f in flags for f in str(isa).split())]
    if not listed:
        return None
    named = get_cpp_compiler()
    compiler = shutil.which(named) or named
    stat = os.stat(compiler) if os.path.exists(compiler) else None
    what = {"torch": torch.__version__, "torch_dir": os.path.dirname(torch.__file__), "compiler": compiler,
            "compiler_file": [stat.st_size, stat.st_mtime_ns] if stat else None, "listed": listed}
    key = hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:24]
    return Path(cache_dir(), "sadrl", f"vector-isa-{key}.json"), listed


@functools.cache
def vector_isa_checked() -> bool:
    """Whether inductor's check of the vector instruction sets passed on this machine for every set
    the CPU lists: read from the record, else run once (inductor's own check) and recorded where it passed."""
    try:
        found = _isa_record()
        if found is None:
            return False
        record, listed = found
        if record.is_file():
            return json.loads(record.read_text()).get("passed") == listed
        from torch._inductor import cpu_vec_isa

        passed = [str(isa) for isa in cpu_vec_isa.valid_vec_isa_list()]  # builds and loads a test library per set
        if passed != listed:
            return False
        atomic_write_text(record, json.dumps({"passed": passed}))
        return True
    except Exception:  # anything unexpected in torch's internals: inductor checks as it always does
        return False
