import os

import torch
from hypothesis import HealthCheck, settings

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
