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
EXPECTED = {
    ("pinhole", "project"): (1, 2),
    ("ucm", "project"): (1, 1),
    ("eucm", "project"): (1, 1),
    ("ds", "project"): (1, 1),
    # cx and cy: sums of the pixel gradients, read back after the loop that writes them
    ("pinhole", "unproject"): (1, 3),
    ("ucm", "unproject"): (1, 1),
    ("eucm", "unproject"): (1, 1),
    ("ds", "unproject"): (1, 1),
}
# benchmarks/inductor_code.py's loops_over_points counts the same pattern; it is not imported,
# since importing that script patches inductor's tiling heuristic to record its choices
LOOP = re.compile(r"for\(int64_t x0=static_cast<int64_t>\(0L\)")


def inputs(op: str, generator: torch.Generator) -> torch.Tensor:
    """Points seen and unseen (``project``), or pixels across the 752 x 480 image of the
    cameras' EuRoC calibrations and beyond it (``unproject``), so that neither branch of a
    mask is constant."""
    if op == "project":
        return torch.randn(4096, 3, generator=generator)
    scale = torch.tensor([752.0, 480.0]) * 2
    return (torch.rand(4096, 2, generator=generator) - 0.25) * scale


@pytest.mark.parametrize(("name", "op"), sorted(EXPECTED))
def test_compiled_backward_makes_the_measured_passes(name, op):
    torch._dynamo.reset()
    spec = next(spec for spec in SPECS if spec.model.name == name)
    camera = spec.model(*spec.euroc)
    data = inputs(op, torch.Generator().manual_seed(0)).requires_grad_(True)
    params = camera.params.clone().requires_grad_(True)

    @torch.compile(dynamic=True)
    def evaluate(params, data):
        return getattr(spec.model.from_params(params, check=False), op)(data)

    def step():
        out, valid = evaluate(params, data)
        return torch.autograd.grad((out * valid[..., None]).sum(), (params, data))

    grads, codes = run_and_get_code(step)
    assert all(torch.isfinite(grad).all() for grad in grads)
    loops = tuple(len(LOOP.findall(code)) for code in codes)
    assert loops == EXPECTED[name, op], f"{name} {op}: loops (forward, backward) {loops}"
