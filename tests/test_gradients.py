"""Gradients: against finite differences where valid, finite (and zero where masked) elsewhere."""

import math

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from models_spec import ARIA_RGB, ARIA_SLAM_LEFT, F64, SPEC_IDS, SPECS, directions
from unicam.numerics import plane_quotients

EDGE_EXTRAS = {
    "pinhole": [()],
    "ucm": [(0.0,), (0.5,), (1.0,), (0.75,)],
    "eucm": [(0.0, 1e-9), (0.5, 1e-9), (1.0, 1.0), (0.7, 1e-9), (0.5, 50.0), (1.0, 1e-9)],
    "ds": [(-1.0, 0.0), (1.0, 0.0), (-1.0, 1.0), (1.0, 1.0), (1.0, 0.5), (0.0, 0.5), (0.9, 0.7)],
    # zero distortion (equidistant), T265, a fold at 33 degrees, no fold and a fold past 90
    "kb4": [
        (0.0, 0.0, 0.0, 0.0),
        (-0.006762412326815424, 0.045170283325720005, -0.043515167278210636, 0.008374959821591333),
        (-1.0, 0.0, 0.0, 0.0),
        (0.1, 0.05, 0.05, 0.01),
        (-0.1, -0.05, -0.05, -0.01),
    ],
    # zero distortion, EuRoC (no edge), tangential only (an edge at r = 1 / (6 |p|)), a radial
    # fold, and strong coefficients with an edge near r = 0.7
    "radtan": [
        (0.0, 0.0, 0.0, 0.0),
        (-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05),
        (0.0, 0.0, 0.005, 0.0),
        (-0.3, 0.0, 0.0, 0.0),
        (-0.5, -0.2, 0.005, 0.005),
    ],
    # RadTan, EuRoC's radtan at xi = 1 (UCM's widest) and at VINS-Fusion's EuRoC xi = 3.6, the
    # T265 (xi = 2), a fold with xi = 0.5
    "mei": [
        (0.0, 0.0, 0.0, 0.0, 0.0),
        (1.0, -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05),
        (3.6313355285286337, 1.1757726639872075, 15.491281051140213, -8.12e-04, 6.73e-04),
        (2.001096742981025, 0.26251514138713067, -0.8542295909903589, 0.005012, 0.000396),
        (0.5, -0.5, -0.2, 0.005, 0.005),
    ],
    # RadTan, ROS's rational calib8.ini, thin prism only, a denominator that vanishes at
    # r = 1 / sqrt(0.6), and everything strong
    "opencv": [
        (0.0,) * 12,
        (0.189544, -0.018229, -0.00063, 5.4e-05, -0.000212, 0.543582, -0.027892, 0.0, 0, 0, 0, 0),
        (0.0,) * 8 + (0.002, 0.001, -0.002, 0.001),
        (0.0,) * 5 + (-0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        (-0.5, -0.2, 0.005, 0.005, 0.05, 0.6, 0.1, 0.05, 0.002, 0.001, 0.002, 0.001),
    ],
    # the pinhole, next to it (the series), SVO's ATAN camera, the end of the range
    "fov": [(0.0,), (1e-9,), (1e-3,), (0.932,), (3.0,)],
    # KB4 (equidistant), the T265 with COLMAP's oracle terms, prism only, a fold at 33
    # degrees, everything strong
    "thin_prism_fisheye": [
        (0.0,) * 8,
        (-0.00676, 0.04517, 1e-4, -2e-4, -0.04352, 0.00837, 3e-4, -1e-4),
        (0.0,) * 6 + (0.002, -0.002),
        (-1.0,) + (0.0,) * 7,
        (-0.1, -0.05, 0.002, 0.002, -0.05, -0.01, 0.002, 0.002),
    ],
    # the equidistant fisheye, Aria's left SLAM camera and its RGB camera (projectaria_tools'
    # mps_sample online_calibration.jsonl; the RGB's radial terms are large), prism only, a
    # fold at 33 degrees, everything strong
    "rad_tan_thin_prism_fisheye": [
        (0.0,) * 12,
        ARIA_SLAM_LEFT[4:],
        ARIA_RGB[4:],
        (0.0,) * 6 + (0.0, 0.0, 0.003, -0.002, -0.003, 0.002),
        (-1.0,) + (0.0,) * 11,
        (-0.1, -0.05, -0.08, -0.01, -0.002, -0.0005, 0.004, 0.004, 0.004, 0.004, 0.004, 0.004),
    ],
}

# RadTan's quintic term makes pixels 1e7 px out at 87 degrees, where finite differences drown
# in rounding; sample it up to a normalised radius of 3, as the unprojection check does.
PROJECT_GRADCHECK_LIMIT = {
    "radtan": math.atan(3.0),
    "mei": math.atan(3.0),
    "opencv": math.atan(3.0),
}

# The origin, the axes both ways, points just either side of z = 0, tiny and large points.
EDGE_POINTS = torch.tensor(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [1.0, 1.0, -1e-12],
        [1.0, 1.0, 1e-12],
        [1e-30, 0.0, 0.0],
        [0.0, 0.0, -1e-30],
        [3.0, -2.0, -5.0],
        [1e8, 1e8, 1.0],
    ],
    dtype=F64,
)


def edge_pixels(camera, spec):
    """The principal point, far outside, and each side of the unprojection circle."""
    fx, fy, cx, cy = camera.params[:4].tolist()
    r2_max = spec.r2_max(*camera.params[4:].tolist())
    radii = [0.0, 1.0, 1e6]
    if math.isfinite(r2_max):
        r = math.sqrt(r2_max)
        radii += [r, r * (1 - 1e-12), r * (1 + 1e-12), r * 2]
    r = torch.tensor(radii, dtype=F64)
    return torch.stack((fx * r + cx, fy * r * 0.0 + cy), -1)


def edge_cameras():
    for spec in SPECS:
        for extra in EDGE_EXTRAS[spec.name]:
            yield pytest.param(spec, extra, id=f"{spec.name}-{extra}")


def check_finite_and_masked(camera_params, inputs, outputs, valid):
    loss = torch.where(valid[..., None], outputs, torch.zeros_like(outputs)).sum()
    grad_in, grad_params = torch.autograd.grad(loss, (inputs, camera_params), retain_graph=True)
    assert torch.isfinite(outputs).all()
    assert torch.isfinite(grad_in).all() and torch.isfinite(grad_params).all()
    assert (grad_in[~valid] == 0).all()
    # and the unmasked outputs have finite gradients too
    grad_in, grad_params = torch.autograd.grad(outputs.sum(), (inputs, camera_params))
    assert torch.isfinite(grad_in).all() and torch.isfinite(grad_params).all()


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32], ids=["f64", "f32"])
@pytest.mark.parametrize(("spec", "extra"), list(edge_cameras()))
def test_finite_everywhere_on_edge_cases(spec, extra, dtype):
    params = torch.tensor([300.0, 310.0, 320.0, 240.0, *extra], dtype=F64).to(dtype)
    params.requires_grad_(True)
    camera = spec.model.from_params(params)
    points = EDGE_POINTS.to(dtype).requires_grad_(True)
    pixels, valid = camera.project(points)
    check_finite_and_masked(params, points, pixels, valid)
    assert not valid[0], "the origin has no projection"
    pixels_in = edge_pixels(camera.detach().to(F64), spec).to(dtype).requires_grad_(True)
    rays, valid = camera.unproject(pixels_in)
    check_finite_and_masked(params, pixels_in, rays, valid)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32], ids=["f64", "f32"])
@pytest.mark.parametrize(("spec", "extra"), list(edge_cameras()))
def test_finite_everywhere_with_denormals_flushed(spec, extra, dtype, denormals_flushed):
    """Eager code stays finite where the process flushes denormals (``denormals_flushed``,
    conftest.py): a guard built on the smallest subnormal reads zero there."""
    test_finite_everywhere_on_edge_cases(spec, extra, dtype)


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
any_point = st.tuples(finite, finite, finite) | st.sampled_from(EDGE_POINTS.tolist())


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(
    data=st.data(),
    points=st.lists(any_point, min_size=1, max_size=8),
    pixel=st.tuples(finite, finite),
)
def test_finite_everywhere_on_arbitrary_inputs(spec, data, points, pixel):
    extra = data.draw(spec.extra(), label="extra")
    params = torch.tensor([300.0, 310.0, 320.0, 240.0, *extra], dtype=F64, requires_grad=True)
    camera = spec.model.from_params(params)
    points = torch.tensor(points, dtype=F64, requires_grad=True)
    pixels, valid = camera.project(points)
    check_finite_and_masked(params, points, pixels, valid)
    pixels_in = torch.tensor([pixel], dtype=F64) * 10
    pixels_in.requires_grad_(True)
    rays, valid = camera.unproject(pixels_in)
    check_finite_and_masked(params, pixels_in, rays, valid)


def reference_cases():
    for spec in SPECS:
        yield pytest.param(spec, spec.euroc[4:], id=f"{spec.name}-euroc")
        for extra in EDGE_EXTRAS[spec.name][-2:]:
            if spec.name == "ds" and abs(extra[0]) == 1:
                continue
            yield pytest.param(spec, extra, id=f"{spec.name}-{extra}")


@pytest.mark.parametrize(("spec", "extra"), list(reference_cases()))
def test_gradcheck_project(spec, extra):
    linear = torch.tensor([300.0, 310.0, 320.0, 240.0], dtype=F64)
    params = torch.cat((linear, torch.tensor(extra, dtype=F64))).requires_grad_(True)
    limit = min(spec.half_angle(*extra), math.pi, PROJECT_GRADCHECK_LIMIT.get(spec.name, math.pi))
    limit -= 0.05
    theta = torch.linspace(0.01, limit, 6, dtype=F64)
    points = (directions(theta, torch.linspace(0.3, 5.0, 6, dtype=F64)) * 2.5).requires_grad_(True)
    _, valid = spec.model.from_params(params.detach()).project(points.detach())
    assert valid.all()

    def project(points, params):
        return spec.model.from_params(params, check=False).project(points)[0]

    assert torch.autograd.gradcheck(project, (points, params), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_gradcheck_floored_plane_quotients():
    """The compiled pinhole's quotients (``plane_quotients`` with the domain's boundary: a
    floor outside it, where the gradient to ``z`` is zero), backward and forward mode against
    finite differences, on points inside the domain and clearly outside it (behind the camera,
    and in front of it but past the relative margin), away from the boundary where the
    function has its kink."""
    g = torch.Generator().manual_seed(3)
    x, y = torch.randn(2, 12, generator=g, dtype=F64)
    z = torch.cat(
        (torch.rand(4, generator=g, dtype=F64) + 0.5, -torch.rand(4, generator=g, dtype=F64))
    )
    boundary = torch.maximum(x.abs(), y.abs()) * 0.1  # a wide margin: the kink is far from z
    z = torch.cat((z, boundary[8:] * 0.5))
    inputs = tuple(t.clone().requires_grad_(True) for t in (x, y, z))

    def quotients(x, y, z):
        return plane_quotients(x, y, z, boundary)

    assert torch.autograd.gradcheck(quotients, inputs, check_forward_ad=True)
    (mx, my), inside = quotients(*inputs), z > boundary
    assert inside[:4].all() and not inside[4:].any()
    (grad_z,) = torch.autograd.grad(mx.sum() + my.sum(), inputs[2])
    assert (grad_z[~inside] == 0).all() and (grad_z[inside] != 0).all()


@pytest.mark.parametrize(("spec", "extra"), list(reference_cases()))
def test_gradcheck_unproject(spec, extra):
    linear = torch.tensor([300.0, 310.0, 320.0, 240.0], dtype=F64)
    params = torch.cat((linear, torch.tensor(extra, dtype=F64))).requires_grad_(True)
    r2_max = spec.r2_max(*extra)
    r_top = min(math.sqrt(r2_max) * 0.95, 3.0) if math.isfinite(r2_max) else 3.0
    r = torch.linspace(0.0, r_top, 6, dtype=F64)
    phi = torch.linspace(0.3, 5.0, 6, dtype=F64)
    pixels = torch.stack((300 * r * torch.cos(phi) + 320, 310 * r * torch.sin(phi) + 240), -1)
    pixels.requires_grad_(True)

    def unproject(pixels, params):
        return spec.model.from_params(params, check=False).unproject(pixels)[0]

    assert torch.autograd.gradcheck(unproject, (pixels, params), eps=1e-6, atol=1e-5, rtol=1e-4)
