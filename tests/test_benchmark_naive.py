"""The benchmark's naive baselines (benchmarks/naive.py) against unicam: two independent
writings of each model's formula must give the same pixels, rays and gradients wherever both
call a point valid. (Speed is measured by benchmarks/run.py, never asserted here.)"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
import torch

from domains import broadcast_margin
from models_spec import F64, SPEC_IDS, SPECS
from tolerances import assert_masks_agree

_PATH = Path(__file__).resolve().parent.parent / "benchmarks" / "naive.py"
_SPEC = importlib.util.spec_from_file_location("benchmark_naive", _PATH)
naive = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(naive)

# the T265; the others are EuRoC cam0 (for Aria's RGB camera a window of its 2880 x 2880)
SIZE = {"kb4": (848, 800), "thin_prism_fisheye": (848, 800)}


def image_pixels(spec, count=4000, seed=0):
    width, height = SIZE.get(spec.name, (752, 480))
    g = torch.Generator().manual_seed(seed)
    return torch.rand(count, 2, dtype=F64, generator=g) * torch.tensor([width - 1.0, height - 1.0])


def scene(spec):
    """Pixels over the whole image and points on their rays at depths of 0.5 to 20."""
    camera = spec.model(*spec.euroc, dtype=F64)
    pixels = image_pixels(spec)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    g = torch.Generator().manual_seed(1)
    depth = 0.5 + 19.5 * torch.rand(len(pixels), 1, dtype=F64, generator=g)
    return camera, pixels, rays * depth


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_naive_projection_gives_unicams_pixels(spec):
    camera, pixels, points = scene(spec)
    ours, valid = camera.project(points)
    theirs, naive_valid = naive.NAIVE[spec.name][0](camera.params, points)
    assert valid.all() and naive_valid.all()
    torch.testing.assert_close(theirs, ours, rtol=0, atol=1e-9)
    torch.testing.assert_close(ours, pixels, rtol=0, atol=1e-7)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_naive_unprojection_gives_unicams_rays(spec):
    camera, pixels, _ = scene(spec)
    ours, valid = camera.unproject(pixels)
    theirs, naive_valid = naive.NAIVE[spec.name][1](camera.params, pixels)
    assert valid.all() and naive_valid.all()
    # the iterative ones stop at float32 precision (benchmarks/naive.py says why)
    tolerance = (
        1e-7
        if spec.name
        in ("kb4", "radtan", "mei", "opencv", "thin_prism_fisheye", "rad_tan_thin_prism_fisheye")
        else 1e-12
    )
    torch.testing.assert_close(theirs, ours, rtol=0, atol=tolerance)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_naive_gradients_are_unicams(spec, monkeypatch):
    # iterated to float64 convergence: differentiated through, a partly converged fixed
    # point has partly converged derivatives
    monkeypatch.setattr(naive, "RADTAN_ITERATIONS", 40)
    monkeypatch.setattr(naive, "OPENCV_ITERATIONS", 60)
    camera, pixels, points = scene(spec)
    params = camera.params.clone().requires_grad_(True)
    ours = spec.model.from_params(params)
    for index, (inputs, method) in enumerate(((points, "project"), (pixels, "unproject"))):
        inputs = inputs[:500].clone().requires_grad_(True)
        g = torch.Generator().manual_seed(index)
        weights = torch.randn(*inputs.shape[:-1], 2 + index, dtype=F64, generator=g)
        mine = (getattr(ours, method)(inputs)[0] * weights).sum()
        theirs = (naive.NAIVE[spec.name][index](params, inputs)[0] * weights).sum()
        for a, b in zip(
            torch.autograd.grad(mine, (inputs, params)),
            torch.autograd.grad(theirs, (inputs, params)),
            strict=True,
        ):
            torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("spec", SPECS[1:4], ids=SPEC_IDS[1:4])
def test_naive_masks_are_the_exact_domain(spec):
    """For the unified models the naive masks are the design's exact conditions: they agree
    with unicam's everywhere but within rounding of the boundary."""
    camera = spec.model(*spec.euroc, dtype=F64)
    g = torch.Generator().manual_seed(2)
    points = torch.randn(20000, 3, dtype=F64, generator=g)
    _, valid = camera.project(points)
    _, naive_valid = naive.NAIVE[spec.name][0](camera.params, points)
    margin = broadcast_margin("project", spec.name, camera.params, points)
    assert_masks_agree(valid, naive_valid, margin, 16, F64, "projection masks")
    pixels = torch.randn(20000, 2, dtype=F64, generator=g) * 800 + 300
    _, valid = camera.unproject(pixels)
    _, naive_valid = naive.NAIVE[spec.name][1](camera.params, pixels)
    margin = broadcast_margin("unproject", spec.name, camera.params, pixels)
    assert_masks_agree(valid, naive_valid, margin, 16, F64, "unprojection masks")
    assert 0 < valid.double().mean() < 1 or math.isinf(spec.r2_max(*spec.euroc[4:]))
