"""How the numerical cores are compiled: the env core's CPU code as scalar loops, the others vectorised.

The case runs in a fresh interpreter with an empty compile cache of its own, whose generated C++
sources it reads.
"""

import json
import os
import subprocess
import sys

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
