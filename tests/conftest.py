import os
import random

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, settings


def _inductor_cache_per_instruction_set() -> None:
    """One inductor cache folder per instruction set ATen dispatches to.

    torch's compiled-graph cache keys a graph's generated code by the graph, the inductor
    config and the compiler flags, but not by the vector width the code generator assumed, so
    with one shared folder a kernel generated under AVX-512 is reused under
    ATEN_CPU_CAPABILITY=avx2 and compiled with AVX2 flags (half of every bool store is then
    never written), and the reverse overruns its buffers and corrupts the heap. The suite runs
    under several settings in one CI job (dev.py test), so it keeps their caches apart; an
    explicit TORCHINDUCTOR_CACHE_DIR is left alone.
    """
    if "TORCHINDUCTOR_CACHE_DIR" in os.environ:
        return
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    capability = torch.backends.cpu.get_cpu_capability().lower()
    os.environ["TORCHINDUCTOR_CACHE_DIR"] = f"{default_cache_dir()}_unicam_{capability}"


_inductor_cache_per_instruction_set()

# Bounded, derandomised examples keep the suite fast and reproducible; UNICAM_HYPOTHESIS=thorough
# runs many more for a local deep check.
settings.register_profile(
    "default",
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", max_examples=2000, deadline=None)
settings.load_profile(os.environ.get("UNICAM_HYPOTHESIS", "default"))

torch.set_num_threads(min(2, torch.get_num_threads()))


@pytest.fixture(autouse=True)
def _seeded_global_rngs():
    """Tests draw from their own seeded generators; should one still reach for torch's, numpy's
    or Python's global RNG (or call code that does), it gets the same numbers on every run."""
    torch.manual_seed(0)
    np.random.seed(0)
    random.seed(0)


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "isa: compares compiled code or the eager fast paths with plain ops, which round "
        "differently on each instruction set; dev.py test runs these again under "
        "ATEN_CPU_CAPABILITY=avx2 and =default",
    )
