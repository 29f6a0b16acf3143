"""One inductor cache folder per instruction set ATen dispatches to, for the test suite and the
benchmarks alike (tests/conftest.py and benchmarks/run.py call ``separate()`` before compiling).

torch's compiled-graph cache keys a graph's generated code by the graph, the inductor config
and the compiler flags, but not by the vector width the code generator assumed, so with one
shared folder a kernel generated under AVX-512 is reused under ATEN_CPU_CAPABILITY=avx2 and
compiled with AVX2 flags (half of every vectorised bool store is then never written: a compiled
``z > 0`` came back 35 % wrong here), the reverse overruns its buffers, and under =default
it does not compile. The suite runs under several settings in one CI job (dev.py test), and the
benchmarks report both instruction sets, so each keeps its caches apart; an explicit
TORCHINDUCTOR_CACHE_DIR is left alone.
"""

from __future__ import annotations

import os

import torch


def separate() -> str:
    """Point TORCHINDUCTOR_CACHE_DIR at this instruction set's own folder (unless it is set);
    the folder in use."""
    if "TORCHINDUCTOR_CACHE_DIR" not in os.environ:
        from torch._inductor.runtime.cache_dir_utils import default_cache_dir

        capability = torch.backends.cpu.get_cpu_capability().lower()
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = f"{default_cache_dir()}_unicam_{capability}"
    return os.environ["TORCHINDUCTOR_CACHE_DIR"]
