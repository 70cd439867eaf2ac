"""How the numerical cores are compiled: the env core's CPU code as scalar loops, the others vectorised,
and the record of inductor's check of the vector instruction sets.

The compilation case runs in a fresh interpreter with an empty compile cache of its own, whose generated C++
sources it reads.
"""

import json
import os
import subprocess
import sys

import pytest
import torch

import sadrl.compiling as compiling

CASE = """
import json, pathlib, sys, torch
from sadrl.compiling import compile_core

def core(table, index, x):  # a gather, a select and arithmetic, as the env core does
    picked = table[index]
    return torch.where(picked > 0.5, picked * x + 1.0, x - picked).sum(-1)

table, index, x = torch.rand(4096), torch.randint(0, 4096, (512, 24)), torch.rand(512, 24)
want = core(table, index, x)
out = {}
cache, seen = pathlib.Path(sys.argv[1]), set()
for vectorize in (True, False):
    torch._dynamo.reset()
    got = compile_core(core, vectorize=vectorize)(table, index, x)
    new = set(cache.rglob("*.cpp")) - seen  # the sources this compilation wrote
    seen |= new
    sources = "".join(p.read_text() for p in new)
    out[str(vectorize)] = {"sources": bool(sources), "vector_code": "at::vec::Vectorized" in sources,
                           "close": torch.allclose(got, want, rtol=1e-5, atol=1e-5)}
out["vector_isa"] = bool(torch._inductor.cpu_vec_isa.pick_vec_isa())  # what inductor found on this machine
print(json.dumps(out))
"""


def test_the_env_cores_compilation_writes_scalar_cpu_loops_and_computes_what_eager_does(tmp_path):
    env = {**os.environ, "TORCHINDUCTOR_CACHE_DIR": str(tmp_path)}  # an empty cache: every source is written
    out = subprocess.run([sys.executable, "-c", CASE, str(tmp_path)], capture_output=True, text=True, timeout=600,
                         env=env, check=True).stdout
    cases = json.loads(out.strip().splitlines()[-1])
    # Inductor's default: vector code where it found vector instructions on this machine.
    assert cases["True"] == {"sources": True, "vector_code": cases["vector_isa"], "close": True}
    assert cases["False"] == {"sources": True, "vector_code": False, "close": True}


# ------------------------------------------------- the record of inductor's vector-set check

@pytest.fixture
def fresh_record(tmp_path, monkeypatch):
    """An empty compile cache of its own and no remembered answer; what the check was asked, counted."""
    from torch._inductor import cpu_vec_isa

    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path))
    compiling.vector_isa_checked.cache_clear()
    found = compiling._isa_record()
    if found is None:
        pytest.skip("the CPU lists no vector instruction set inductor knows")
    calls, listed = [], found[1]

    def check(passed):
        def valid_vec_isa_list():
            calls.append(1)
            return [isa for isa in cpu_vec_isa.supported_vec_isa_list if str(isa) in passed]
        monkeypatch.setattr(cpu_vec_isa, "valid_vec_isa_list", valid_vec_isa_list)
    yield tmp_path, listed, calls, check
    compiling.vector_isa_checked.cache_clear()


def test_a_passed_check_is_recorded_once_and_read_by_later_processes(fresh_record):
    cache, listed, calls, check = fresh_record
    check(listed)
    assert compiling.vector_isa_checked() and len(calls) == 1
    records = list(cache.glob("sadrl/vector-isa-*.json"))
    assert len(records) == 1 and json.loads(records[0].read_text()) == {"passed": listed}
    compiling.vector_isa_checked.cache_clear()  # as a new process
    assert compiling.vector_isa_checked() and len(calls) == 1  # read, not checked again


def test_a_failed_check_is_not_recorded_and_inductor_checks_as_usual(fresh_record, monkeypatch):
    cache, listed, calls, check = fresh_record
    check(listed[1:])  # the widest set fails to build or load
    assert not compiling.vector_isa_checked()
    assert not list(cache.glob("sadrl/vector-isa-*"))
    compiling.vector_isa_checked.cache_clear()
    assert not compiling.vector_isa_checked() and len(calls) == 2  # checked again in every process
    seen = []
    monkeypatch.setattr(torch, "compile", lambda fn, **kw: seen.append(kw["options"]) or fn)
    compiling.compile_core(abs)
    assert seen == [None]  # nothing to skip: inductor's own check runs


def test_the_record_lets_the_cores_skip_the_check_unless_the_user_set_it(fresh_record, monkeypatch):
    if torch._inductor.config.cpp.vec_isa_ok is not None:
        pytest.skip("TORCHINDUCTOR_VEC_ISA_OK is set in this environment")
    cache, listed, calls, check = fresh_record
    check(listed)
    seen = []
    monkeypatch.setattr(torch, "compile", lambda fn, **kw: seen.append(kw["options"]) or fn)
    compiling.compile_core(abs, vectorize=False)
    assert seen[-1] == {"cpp.vec_isa_ok": True, "cpp.simdlen": 1}
    with torch._inductor.config.patch({"cpp.vec_isa_ok": False}):  # as TORCHINDUCTOR_VEC_ISA_OK=0 sets it
        compiling.compile_core(abs)
    assert seen[-1] is None
    assert torch._inductor.config.cpp.vec_isa_ok is None  # restored for the tests after
