"""The whole finite range of each dtype, for every model: points and pixels from subnormals to
the largest finite value project and unproject to finite values with finite gradients, and an
in-front point of any size projects like a rescaled copy of itself (a central camera sees
directions only). And the dtype rule: results in the promoted dtype of camera and input, half
precision computed in float32."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from domains import assert_gradient_of_copies, broadcast_margin, points_of_every_binade
from models_spec import SPECS, linear_params
from tolerances import assert_masks_agree, assert_within, pixel_tolerance
from unicam import Cylindrical, Equirectangular
from unicam.numerics import far_radius

MODELS = [(spec.model, spec.euroc) for spec in SPECS] + [
    (Equirectangular, tuple(Equirectangular.full((512, 256)).params.tolist())),
    (Cylindrical, (100.0, 100.0, 320.0, 240.0)),
]
IDS = [model.name for model, _ in MODELS]
EXTRA = {spec.name: spec.extra for spec in SPECS}  # hypothesis strategies of the extra params


def parameters(model, data):
    """A camera of the model from hypothesis: its whole admissible range (models_spec)."""
    linear = data.draw(linear_params, label="linear")
    extra = data.draw(EXTRA[model.name](), label="extra") if model.name in EXTRA else ()
    return (*linear, *extra)


# (camera dtype, input dtype): float32, float64, and half-precision inputs of either camera
DTYPES = [
    (torch.float32, torch.float32),
    (torch.float64, torch.float64),
    (torch.float32, torch.float16),
    (torch.float16, torch.float16),
    (torch.bfloat16, torch.bfloat16),
]
DTYPE_IDS = ["f32", "f64", "f32-f16", "f16", "bf16"]
COUNT = 8  # points or pixels per example


def finite_floats(dtype):
    """Every finite value of the dtype, subnormals and the largest included (hypothesis
    favours the ends of the range and the special values of the format)."""
    if dtype == torch.bfloat16:  # bfloat16 has float32's range: draw float32, round
        dtype = torch.float32
    width = {torch.float16: 16, torch.float32: 32}.get(dtype, 64)
    big = torch.finfo(dtype).max
    return st.floats(min_value=-big, max_value=big, width=width)


def tensor_of(values, shape, dtype):
    tensor = torch.tensor(values, dtype=torch.float64).reshape(shape)
    if dtype == torch.bfloat16:  # rounding to bfloat16 may overflow the largest float32
        big = torch.finfo(torch.bfloat16).max
        tensor = tensor.clamp(-big, big)
    return tensor.to(dtype)


def finite(tensor):
    return bool(torch.isfinite(tensor).all())


@pytest.mark.parametrize(("camera_dtype", "dtype"), DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize(("model", "reference"), MODELS, ids=IDS)
@settings(max_examples=25)
@given(data=st.data())
def test_every_finite_point_projects_to_finite_pixels_and_gradients(
    model, reference, camera_dtype, dtype, data
):
    values = data.draw(st.lists(finite_floats(dtype), min_size=3 * COUNT, max_size=3 * COUNT))
    points = tensor_of(values, (COUNT, 3), dtype).requires_grad_(True)
    params = torch.tensor(parameters(model, data), dtype=camera_dtype).requires_grad_(True)
    pixels, valid = model.from_params(params).project(points)
    assert pixels.dtype == torch.promote_types(camera_dtype, dtype)
    assert finite(pixels), (points, pixels)
    (pixels * valid[..., None]).sum().backward()
    assert finite(points.grad) and finite(params.grad), (points, points.grad, params.grad)
    # the mask is the domain's, at any scale (the margin is scale-free)
    compute = torch.promote_types(camera_dtype, dtype)
    compute = torch.float64 if compute == torch.float64 else torch.float32
    margin = broadcast_margin("project", model.name, params.detach(), points.detach(), compute)
    assert_masks_agree(valid, margin > 0, margin, 64, compute, f"{model.name} mask")


@pytest.mark.parametrize(("camera_dtype", "dtype"), DTYPES, ids=DTYPE_IDS)
@pytest.mark.parametrize(("model", "reference"), MODELS, ids=IDS)
@settings(max_examples=25)
@given(data=st.data())
def test_every_finite_pixel_unprojects_to_finite_rays_and_gradients(
    model, reference, camera_dtype, dtype, data
):
    values = data.draw(st.lists(finite_floats(dtype), min_size=2 * COUNT, max_size=2 * COUNT))
    pixels = tensor_of(values, (COUNT, 2), dtype).requires_grad_(True)
    params = torch.tensor(parameters(model, data), dtype=camera_dtype).requires_grad_(True)
    rays, valid = model.from_params(params).unproject(pixels)
    assert finite(rays), (pixels, rays)
    norm = rays[valid].double().norm(dim=-1)
    assert torch.allclose(norm, torch.ones_like(norm), atol=1e-2), "unit rays where valid"
    (rays * valid[..., None]).sum().backward()
    assert finite(pixels.grad) and finite(params.grad), (pixels, pixels.grad, params.grad)
    if model.name not in (
        "kb4",
        "radtan",
        "mei",
        "opencv",
        "thin_prism_fisheye",
        "rad_tan_thin_prism_fisheye",
    ):  # the iterative ones: their own tests
        compute = torch.promote_types(camera_dtype, dtype)
        compute = torch.float64 if compute == torch.float64 else torch.float32
        margin = broadcast_margin(
            "unproject", model.name, params.detach(), pixels.detach(), compute
        )
        if model.name == "ds" and abs(float(params.detach()[4])) == 1:
            # past 8 far_radius a pixel is pulled in, and DS at xi = +-1 with alpha below
            # 1 / far_radius has its s = 0 circle (r = 1 / alpha) beyond: docs/conventions.md
            fx, fy, cx, cy = params.detach().double()[:4]
            u, v = pixels.detach().double().unbind(-1)
            r = torch.hypot((u - cx) / fx, (v - cy) / fy)
            margin = torch.where(r > 8 * far_radius(compute), 0.0, margin)
        assert_masks_agree(valid, margin > 0, margin, 64, compute, f"{model.name} mask")


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64], ids=["f32", "f64"])
@pytest.mark.parametrize(("model", "reference"), MODELS, ids=IDS)
def test_points_of_any_size_project_like_a_rescaled_copy(model, reference, dtype):
    """In-front points scaled by every power of two the dtype holds, from the largest finite
    down to subnormal, all in one tensor: every one valid, and its pixel that of its copy
    scaled back into the ordinary range (exactly so, to the last bit: scaling by a power of
    two is exact and each operation of a projection commutes with it, a square root with an
    even power)."""
    camera = model(*reference, dtype=dtype)
    points, copies, exponent = points_of_every_binade(model, reference, dtype)
    pixels, valid = camera.project(points)
    expected, expected_valid = camera.project(copies)
    assert expected_valid.all(), "the copies lie inside the domain"
    assert valid.all(), f"{int((~valid).sum())} in-front points called invalid"
    torch.testing.assert_close(pixels, expected, rtol=0, atol=0)
    # and the gradient is the exact one: that of the copy, times the copy's scale
    points.requires_grad_(True)
    copies.requires_grad_(True)
    camera.project(points)[0].sum().backward()
    camera.project(copies)[0].sum().backward()
    assert_gradient_of_copies(points.grad, copies.grad, exponent, dtype)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.bfloat16, torch.float16])
@pytest.mark.parametrize(("model", "reference"), MODELS, ids=IDS)
def test_the_issues_overflow_reproducer(model, reference, dtype):
    """Issue 13: a point near the float maximum and one of 1e-20, both in front of the camera,
    project to finite pixels with finite gradients, both valid (float16 cannot hold them: its
    largest finite value and its smallest subnormal instead)."""
    if dtype == torch.float16:
        values = [[3e4, 0.0, 3e4], [6e-8, 0.0, 6e-8]]
    else:
        values = [[1e38, 0.0, 1e38], [1e-20, 0.0, 1e-20]]
    P = torch.tensor(values, dtype=dtype, requires_grad=True)
    params = torch.tensor(reference, dtype=dtype, requires_grad=True)
    pixels, valid = model.from_params(params).project(P)
    assert valid.tolist() == [True, True]
    assert finite(pixels)
    pixels.sum().backward()
    assert finite(P.grad) and finite(params.grad)
    # both are the direction (1, 0, 1): one pixel, but for the roundings of two mantissas
    compute = torch.float64 if dtype == torch.float64 else torch.float32
    tolerance = pixel_tolerance(pixels[1].detach(), params.detach(), 8, compute)
    if dtype in (torch.float16, torch.bfloat16):  # and of the final rounding to half
        tolerance = tolerance + pixels[1].detach().double().abs() * torch.finfo(dtype).eps
    assert_within(pixels[0].detach(), pixels[1].detach(), tolerance, "one direction")


@pytest.mark.parametrize(("model", "reference"), MODELS, ids=IDS)
def test_half_precision_is_computed_in_float32(model, reference):
    """float16 points with a float16 camera give the float32 result rounded once (the same
    kernels on the same values in this process, hence bit for bit); a computation in float16
    itself would not (checked on the pinhole's formula)."""
    g = torch.Generator().manual_seed(3)
    points = torch.randn(200, 3, generator=g)
    points[:, 2] = points[:, 2].abs() + 1
    points = points.half()
    half = model(*reference, dtype=torch.float16)
    pixels, valid = half.project(points)
    assert pixels.dtype == torch.float16
    reference32, valid32 = half.to(torch.float32).project(points.float())
    assert torch.equal(valid, valid32)
    assert torch.equal(pixels, reference32.half())
    pixels_mixed, _ = half.to(torch.float32).project(points)  # float32 camera: float32 out
    assert pixels_mixed.dtype == torch.float32 and torch.equal(pixels_mixed, reference32)
    rays, ray_valid = half.unproject(pixels)
    rays32, ray_valid32 = half.to(torch.float32).unproject(pixels.float())
    assert torch.equal(ray_valid, ray_valid32) and torch.equal(rays, rays32.half())
    if model.name == "pinhole":
        fx, fy, cx, cy = half.params.unbind(-1)
        x, y, z = points.unbind(-1)
        in_half = torch.stack((fx * (x / z) + cx, fy * (y / z) + cy), -1)
        assert not torch.equal(in_half, pixels), "the test tells float16 arithmetic apart"
