"""How the numerical cores are compiled: scalar CPU kernels, chosen once per process and only where consistent.

Each case runs in a fresh interpreter: the choice is inductor's, for the whole process.
"""

import json
import os
import subprocess
import sys

import pytest

CASE = """
import json, sys, torch
from torch._inductor import cpu_vec_isa
import torch._inductor.config as config
if sys.argv[1] == "compiled-before":
    cpu_vec_isa.valid_vec_isa_list()  # what inductor's first CPU compilation does
from sadrl.compiling import compile_core
f = compile_core(lambda x: (x * 2).sum())
x = torch.arange(10.0)
out = float(f(x)) if sys.argv[1] == "run" else None
print(json.dumps({"vec_isa_ok": config.cpp.vec_isa_ok, "out": out}))
"""


def _case(name: str, **env) -> dict:
    environ = {k: v for k, v in os.environ.items() if k != "TORCHINDUCTOR_VEC_ISA_OK"}
    out = subprocess.run([sys.executable, "-c", CASE, name], capture_output=True, text=True, timeout=600,
                         env={**environ, **env}, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_the_cores_get_scalar_cpu_kernels_in_a_fresh_process():
    assert _case("fresh")["vec_isa_ok"] is False


@pytest.mark.slow
def test_the_environment_variable_decides_where_it_is_set():
    assert _case("fresh", TORCHINDUCTOR_VEC_ISA_OK="1")["vec_isa_ok"] is True


def test_a_process_that_compiled_cpu_code_before_keeps_inductors_choice():
    """Inductor keeps the vector instructions it found at its first CPU compilation; switching
    vectorisation off after that would mix the two in one kernel."""
    assert _case("compiled-before")["vec_isa_ok"] is None


@pytest.mark.slow
def test_a_core_compiled_with_scalar_kernels_computes_what_eager_does(tmp_path):
    case = _case("run", TORCHINDUCTOR_CACHE_DIR=str(tmp_path / "inductor"))
    assert case["vec_isa_ok"] is False and case["out"] == 90.0
