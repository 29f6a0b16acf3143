"""CameraModel.project_jacobian and unproject_jacobian against central finite differences.

For every model, over its parameter range (hypothesis, models_spec's strategies) and points
inside its projection domain: each column of the Jacobian for the point (or pixel) and for
every parameter agrees with a central difference of ``project`` (``unproject``) itself, in
float64. Also the shapes under batching and the returned value and mask.
"""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models_spec import F64, SPEC_IDS, SPECS, directions, linear_params

STEP = 1e-6
# The unprojection's central differences in the parameters take this step instead: the
# theta^11 and theta^13 coefficients of RAD_TAN_THIN_PRISM_FISHEYE move a ray 120 degrees off
# the axis by 3e3 and 1e4 per unit, and a step of 1e-6 leaves the linear range (the difference's
# error falls as step^2: 4e-4 and 1e-2 relative at 1e-6, 4e-8 and 1e-6 at 1e-8).
UNPROJECT_PARAM_STEP = {"rad_tan_thin_prism_fisheye": 1e-8}


def central_difference(function, x: torch.Tensor, step: float) -> torch.Tensor:
    """``d function / d x`` ``(*, D, W)`` column by column; ``function`` maps ``(*, W)``
    to ``(*, D)``."""
    columns = []
    for j in range(x.shape[-1]):
        offset = torch.zeros_like(x)
        offset[..., j] = step
        columns.append((function(x + offset) - function(x - offset)) / (2 * step))
    return torch.stack(columns, -1)


def sample_points(spec, extra, count: int, generator: torch.Generator) -> torch.Tensor:
    # well inside the projection domain (and RadTan's polynomial within a sane radius)
    limit = min(spec.half_angle(*extra), math.radians(150.0)) * 0.8
    if spec.name == "radtan":
        limit = min(limit, math.atan(1.5))
    theta = torch.rand(count, generator=generator, dtype=F64) * limit
    phi = torch.rand(count, generator=generator, dtype=F64) * 2 * math.pi
    depth = 0.5 + 4 * torch.rand(count, 1, generator=generator, dtype=F64)
    return directions(theta, phi) * depth


def interior(spec):
    """The spec's parameters, DS's xi kept within 0.99 of its bounds: a central difference
    there straddles the bound at |xi| = 1 and loses about 1 / (1 + xi) digits next to -1 (the
    cancellations tests/test_roundtrip.py bounds), while the Jacobian is the same automatic
    differentiation at every xi; masks and values at the bounds have their own tests."""
    if spec.name != "ds":
        return spec.extra()
    return spec.extra().filter(lambda extra: abs(extra[0]) <= 0.99)


def assert_close_relative(actual, expected, tolerance):
    scale = expected.abs().amax(-1, keepdim=True).clamp(min=1.0)
    error = ((actual - expected).abs() / scale).max()
    assert error < tolerance, f"relative error {float(error):.3g}"


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@settings(max_examples=12, deadline=None)
@given(linear=linear_params, data=st.data(), seed=st.integers(0, 2**31 - 1))
def test_project_jacobian_matches_finite_differences(spec, linear, data, seed):
    extra = data.draw(interior(spec))
    camera = spec.camera(linear, extra)
    g = torch.Generator().manual_seed(seed)
    points = sample_points(spec, extra, 64, g)
    pixels, J_points, J_params, valid = camera.project_jacobian(points)
    expected, expected_valid = camera.project(points)
    assert torch.equal(valid, expected_valid)
    assert torch.allclose(pixels, expected, rtol=0, atol=1e-9)
    ok = valid
    assert bool(ok.all()), "the sampled points lie inside the domain"
    numeric_points = central_difference(lambda p: camera.project(p)[0], points, STEP)
    assert_close_relative(J_points, numeric_points, 1e-5)
    params = camera.params
    columns = []
    for j in range(len(params)):
        step = STEP * max(1.0, abs(float(params[j])))
        offset = torch.zeros_like(params)
        offset[j] = step
        plus = type(camera).from_params(params + offset, check=False).project(points)[0]
        minus = type(camera).from_params(params - offset, check=False).project(points)[0]
        columns.append((plus - minus) / (2 * step))
    numeric_params = torch.stack(columns, -1)
    assert_close_relative(J_params, numeric_params, 1e-5)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@settings(max_examples=8, deadline=None)
@given(linear=linear_params, data=st.data(), seed=st.integers(0, 2**31 - 1))
def test_unproject_jacobian_matches_finite_differences(spec, linear, data, seed):
    extra = data.draw(interior(spec))
    camera = spec.camera(linear, extra)
    g = torch.Generator().manual_seed(seed)
    pixels, valid = camera.project(sample_points(spec, extra, 48, g))
    pixels = pixels[valid]
    rays, J_pixels, J_params, ok = camera.unproject_jacobian(pixels)
    expected, expected_ok = camera.unproject(pixels)
    assert torch.equal(ok, expected_ok)
    assert torch.allclose(rays, expected, rtol=0, atol=1e-12)
    rays, J_pixels, J_params, pixels = rays[ok], J_pixels[ok], J_params[ok], pixels[ok]
    numeric_pixels = central_difference(lambda p: camera.unproject(p)[0], pixels, 1e-4)
    assert_close_relative(J_pixels * 1e3, numeric_pixels * 1e3, 1e-5)
    params = camera.params
    for j in range(len(params)):
        step = UNPROJECT_PARAM_STEP.get(spec.name, STEP) * max(1.0, abs(float(params[j])))
        offset = torch.zeros_like(params)
        offset[j] = step
        plus = type(camera).from_params(params + offset, check=False).unproject(pixels)[0]
        minus = type(camera).from_params(params - offset, check=False).unproject(pixels)[0]
        numeric = (plus - minus) / (2 * step)
        scale = numeric.abs().max().clamp(min=1e-3)
        error = float((J_params[..., j] - numeric).abs().max() / scale)
        assert error < 1e-4, f"{camera.param_names[j]}: relative error {error:.3g}"


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_jacobian_shapes_under_batching(spec):
    camera = spec.camera(spec.euroc[:4], spec.euroc[4:])
    P = len(camera.param_names)
    batch = type(camera).from_params(camera.params.expand(3, P).clone())
    points = sample_points(spec, spec.euroc[4:], 5, torch.Generator().manual_seed(0))
    # one point set shared by three cameras, and one set per camera
    for inputs, shape in ((points, (3, 5)), (points.expand(3, 5, 3), (3, 5))):
        pixels, J_points, J_params, valid = batch.project_jacobian(inputs)
        assert pixels.shape == (*shape, 2) and valid.shape == shape
        assert J_points.shape == (*shape, 2, 3) and J_params.shape == (*shape, 2, P)
        single = camera.project_jacobian(points)
        assert torch.allclose(J_params[1], single[2]) and torch.allclose(J_points[2], single[1])
    rays, J_pixels, J_params, valid = batch.unproject_jacobian(pixels[0])
    assert J_pixels.shape == (3, 5, 3, 2) and J_params.shape == (3, 5, 3, P)


def test_jacobian_keeps_dtype_and_checks_input():
    from unicam import UCM

    camera = UCM(300.0, 300.0, 320.0, 240.0, 0.6)
    pixels, J_points, J_params, _ = camera.project_jacobian(torch.tensor([[0.1, 0.2, 1.0]]))
    assert pixels.dtype == J_points.dtype == J_params.dtype == torch.float32
    with pytest.raises(ValueError, match="points must have shape"):
        camera.project_jacobian(torch.zeros(4, 2))
    with pytest.raises(ValueError, match="pixels must have shape"):
        camera.unproject_jacobian(torch.zeros(4, 3))
