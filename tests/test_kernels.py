"""How many passes over the points inductor makes of a compiled forward + backward step.

A change in a model's graph can split its backward kernel, so that each pass reads the points
again: a select on a saved mask, a comparison recomputed in a backward (docs/benchmarks.md,
stops 29 to 32). The step stays correct and gets slower, which no value test sees and a
benchmark sees only through this machine's noise. The counts are those torch 2.13's inductor
makes (the version constraints.txt pins); another version may fuse differently, so the test
is skipped there. Not marked ``isa``: the loops do not depend on the instruction set, and
each inductor build of a backward takes seconds.
"""

from __future__ import annotations

import re

import pytest
import torch
from torch._inductor.utils import run_and_get_code

from models_spec import SPECS

pytestmark = pytest.mark.skipif(
    not torch.__version__.startswith("2.13."),
    reason="the loop counts are those of torch 2.13's inductor",
)

# (forward, backward) loops over the points, as docs/benchmarks.md reads them off the code
EXPECTED = {"pinhole": (1, 2), "ucm": (1, 1)}
# benchmarks/inductor_code.py's loops_over_points counts the same pattern; it is not imported,
# since importing that script patches inductor's tiling heuristic to record its choices
LOOP = re.compile(r"for\(int64_t x0=static_cast<int64_t>\(0L\)")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_compiled_projection_backward_makes_the_measured_passes(name):
    torch._dynamo.reset()
    spec = next(spec for spec in SPECS if spec.model.name == name)
    camera = spec.model(*spec.euroc)
    # points seen and unseen, so that neither branch of a mask is constant
    generator = torch.Generator().manual_seed(0)
    points = torch.randn(4096, 3, generator=generator).requires_grad_(True)
    params = camera.params.clone().requires_grad_(True)

    @torch.compile(dynamic=True)
    def project(params, points):
        return spec.model.from_params(params, check=False).project(points)

    def step():
        pixels, valid = project(params, points)
        return torch.autograd.grad((pixels * valid[..., None]).sum(), (params, points))

    grads, codes = run_and_get_code(step)
    assert all(torch.isfinite(grad).all() for grad in grads)
    loops = tuple(len(LOOP.findall(code)) for code in codes)
    assert loops == EXPECTED[name], f"{name}: loops over the points (forward, backward) {loops}"
