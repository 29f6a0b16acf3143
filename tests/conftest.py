import importlib.util
import os
import random
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, settings


def _inductor_cache_per_instruction_set() -> None:
    """One inductor cache folder per instruction set (benchmarks/isa_cache.py says why)."""
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "isa_cache.py"
    spec = importlib.util.spec_from_file_location("isa_cache", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.separate()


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


@pytest.fixture
def denormals_flushed():
    """torch.set_flush_denormal(True) for one test: subnormal inputs and constants read as 0
    (flush-to-zero and denormals-are-zero), as in a process that asked for it for speed."""
    if not torch.set_flush_denormal(True):
        pytest.skip("this processor cannot flush denormals")
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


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
