"""OpenCV as the outside oracle of the polynomial models, and gradcheck of their unprojection.

KB4 is ``cv2.fisheye`` and RadTan is OpenCV's default model with ``D = [k1, k2, p1, p2]``.
Projections must agree everywhere in front of the camera. OpenCV's undistortion is iterative
and not always right: ``cv2.fisheye.undistortPoints`` can diverge near a fold or land past it
(a second angle with the same radius), and ``cv2.undistortPoints``' fixed-point iteration does
not converge for strong pincushion distortion. So unprojections are compared where OpenCV's
answer is a solution inside the model's domain (it projects back onto the pixel through OpenCV),
and OpenCV must have solved every pixel within 35 degrees and 3/4 of the domain's edge (it fails
from about 45 degrees on strong pincushion RadTan lenses, and at 0.94 of a KB4 fold).
"""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models_spec import F64, SPECS, T265_KB4, kb4_d, linear_params, radtan_distort
from unicam import KB4, RadTan

cv2 = pytest.importorskip("cv2")

KB4_SPEC = next(spec for spec in SPECS if spec.model is KB4)
RADTAN_SPEC = next(spec for spec in SPECS if spec.model is RadTan)
seeds = st.integers(0, 2**31 - 1)
# OpenCV's iterations run to convergence (its defaults stop after 5 or 10 steps)
CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-15)


def matrix(linear):
    fx, fy, cx, cy = linear
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def points_in_front(seed, count=400):
    """Points anywhere with z > 0: near the axis, near 90 degrees, near and far."""
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(count, 3, dtype=F64, generator=g)
    points[:, 2] = points[:, 2].abs() + 1e-3
    return points * torch.logspace(-2, 2, count, dtype=F64)[:, None]


def disk(radius, count, seed):
    """Points (x, y) uniform in a disk, its centre and its edge included."""
    g = torch.Generator().manual_seed(seed)
    r = radius * torch.sqrt(torch.rand(count, dtype=F64, generator=g))
    r = torch.cat((r, torch.tensor([0.0, radius], dtype=F64)))
    phi = torch.empty(r.shape, dtype=F64).uniform_(-math.pi, math.pi, generator=g)
    return r * torch.cos(phi), r * torch.sin(phi)


def to_pixels(linear, mx, my):
    fx, fy, cx, cy = linear
    return torch.stack((fx * mx + cx, fy * my + cy), -1)


def as_cv(array, channels):
    return np.ascontiguousarray(np.asarray(array, dtype=np.float64).reshape(-1, 1, channels))


def well_inside(theta, edge):
    """Angles where OpenCV's undistortion is expected to converge (see the module docstring)."""
    return theta < min(math.radians(35), 0.75 * edge)


def opencv_solutions(project, undistort, pixels, in_domain):
    """OpenCV's undistorted (x/z, y/z), and where it is a solution inside the domain."""
    found = undistort(as_cv(pixels.numpy(), 2)).reshape(-1, 2)
    again = project(as_cv(np.concatenate((found, np.ones((len(found), 1))), 1), 3)).reshape(-1, 2)
    solved = np.abs(again - pixels.numpy()).max(1) < 1e-9
    return torch.from_numpy(found), torch.from_numpy(solved & in_domain(found))


# ------------------------------------------------------------------------------------------------
# KB4 against cv2.fisheye


def fisheye_project(linear, k):
    def project(points):
        return cv2.fisheye.projectPoints(points, np.zeros(3), np.zeros(3), matrix(linear), k)[0]

    return project


def fisheye_undistort(linear, k):
    def undistort(pixels):
        return cv2.fisheye.undistortPoints(pixels, matrix(linear), k, criteria=CRITERIA)

    return undistort


@given(linear=linear_params, extra=KB4_SPEC.extra(), seed=seeds)
def test_kb4_projection_matches_cv2_fisheye(linear, extra, seed):
    camera = KB4(*linear, *extra, dtype=F64)
    points = points_in_front(seed)
    pixels, valid = camera.project(points)
    theta = torch.atan2(points[:, :2].norm(dim=-1), points[:, 2])
    # the mask is the oracle's theta_max; OpenCV projects the folded part too, unmasked
    assert torch.equal(valid, theta < KB4_SPEC.half_angle(*extra))
    expected = fisheye_project(linear, np.array(extra))(as_cv(points.numpy(), 3)).reshape(-1, 2)
    torch.testing.assert_close(
        pixels[valid], torch.from_numpy(expected)[valid], rtol=1e-9, atol=1e-6
    )


@given(linear=linear_params, extra=KB4_SPEC.extra(), seed=seeds)
def test_kb4_unprojection_matches_cv2_fisheye(linear, extra, seed):
    """Pixels at distorted radii up to d(min(theta_max, 85 degrees)), from the oracle's d."""
    theta_max = KB4_SPEC.half_angle(*extra)
    top = min(theta_max, math.radians(85))
    mx, my = disk(kb4_d(top, *extra) * (1 - 1e-9), 400, seed)
    pixels = to_pixels(linear, mx, my)
    camera = KB4(*linear, *extra, dtype=F64)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    k = np.array(extra)
    expected, solved = opencv_solutions(
        fisheye_project(linear, k),
        fisheye_undistort(linear, k),
        pixels,
        lambda found: np.arctan(np.hypot(found[:, 0], found[:, 1])) < theta_max,
    )
    assert solved[well_inside(torch.acos(rays[:, 2]), theta_max)].all()
    got = rays[:, :2] / rays[:, 2:]
    scale = 1 + got.abs().amax(-1, keepdim=True)
    torch.testing.assert_close(
        got[solved] / scale[solved], expected[solved] / scale[solved], rtol=0, atol=1e-10
    )


def test_kb4_t265_image_matches_cv2_fisheye():
    """Every 8th pixel of the T265's 848 x 800 image; OpenCV has no ray past 90 degrees."""
    camera = KB4(*T265_KB4, dtype=F64, size=(848, 800))
    u, v = torch.meshgrid(torch.arange(0, 848, 8.0), torch.arange(0, 800, 8.0), indexing="xy")
    pixels = torch.stack((u, v), -1).reshape(-1, 2).to(F64)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    front = rays[:, 2] > math.cos(math.radians(85))
    linear, k = T265_KB4[:4], np.array(T265_KB4[4:])
    expected, solved = opencv_solutions(
        fisheye_project(linear, k), fisheye_undistort(linear, k), pixels[front], lambda f: True
    )
    assert solved.all()
    got = rays[front, :2] / rays[front, 2:]
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# RadTan against OpenCV's default model


def radtan_project(linear, k):
    def project(points):
        return cv2.projectPoints(points, np.zeros(3), np.zeros(3), matrix(linear), k)[0]

    return project


def radtan_undistort(linear, k):
    def undistort(pixels):
        return cv2.undistortPoints(pixels, matrix(linear), k, criteria=CRITERIA)

    return undistort


@given(linear=linear_params, extra=RADTAN_SPEC.extra(), seed=seeds)
def test_radtan_projection_matches_cv2(linear, extra, seed):
    camera = RadTan(*linear, *extra, dtype=F64)
    points = points_in_front(seed)
    pixels, valid = camera.project(points)
    radius = points[:, :2].norm(dim=-1) / points[:, 2]
    assert torch.equal(valid, radius < math.tan(RADTAN_SPEC.half_angle(*extra)))
    expected = radtan_project(linear, np.array(extra))(as_cv(points.numpy(), 3)).reshape(-1, 2)
    torch.testing.assert_close(
        pixels[valid], torch.from_numpy(expected)[valid], rtol=1e-9, atol=1e-6
    )


@given(linear=linear_params, extra=RADTAN_SPEC.extra(), seed=seeds)
def test_radtan_unprojection_matches_cv2(linear, extra, seed):
    """The distortion (the oracle's own formula) of a disk up to 60 degrees, undistorted."""
    r_max = math.tan(RADTAN_SPEC.half_angle(*extra))
    x, y = disk(min(r_max * (1 - 1e-6), math.tan(math.radians(60))), 400, seed)
    mx, my = radtan_distort(*extra, x, y)
    pixels = to_pixels(linear, mx, my)
    camera = RadTan(*linear, *extra, dtype=F64)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    got = rays[:, :2] / rays[:, 2:]
    torch.testing.assert_close(got, torch.stack((x, y), -1), rtol=0, atol=1e-9)
    k = np.array(extra)
    expected, solved = opencv_solutions(
        radtan_project(linear, k),
        radtan_undistort(linear, k),
        pixels,
        lambda found: np.hypot(found[:, 0], found[:, 1]) < r_max,
    )
    assert solved[well_inside(torch.atan(torch.hypot(x, y)), math.atan(r_max))].all()
    torch.testing.assert_close(got[solved], expected[solved], rtol=0, atol=1e-9)


def test_radtan_euroc_image_matches_cv2():
    """Every 8th pixel of EuRoC's 752 x 480 image with its sensor.yaml calibration."""
    params = RADTAN_SPEC.euroc
    camera = RadTan(*params, dtype=F64, size=(752, 480))
    u, v = torch.meshgrid(torch.arange(0, 752, 8.0), torch.arange(0, 480, 8.0), indexing="xy")
    pixels = torch.stack((u, v), -1).reshape(-1, 2).to(F64)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    linear, k = params[:4], np.array(params[4:])
    expected, solved = opencv_solutions(
        radtan_project(linear, k), radtan_undistort(linear, k), pixels, lambda f: True
    )
    assert solved.all()
    torch.testing.assert_close(rays[:, :2] / rays[:, 2:], expected, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# gradients of the iterative unprojection: the implicit function theorem's, against finite
# differences of the converged solution, for random coefficients, at the centre and towards
# the edge of the domain


@pytest.mark.parametrize("spec", [KB4_SPEC, RADTAN_SPEC], ids=["kb4", "radtan"])
@settings(max_examples=8)
@given(data=st.data(), seed=seeds)
def test_gradcheck_unproject_random_coefficients(spec, data, seed):
    extra = data.draw(spec.extra(), label="extra")
    params = torch.tensor([300.0, 310.0, 320.0, 240.0, *extra], dtype=F64, requires_grad=True)
    r2_max = spec.r2_max(*extra)
    # up to 2 (115 degrees for KB4): further out d(theta) grows like theta^9 in k4 and finite
    # differences with eps = 1e-6 lose the third digit
    r_top = min(math.sqrt(r2_max) * 0.99, 2.0) if math.isfinite(r2_max) else 2.0
    g = torch.Generator().manual_seed(seed)
    r = torch.cat(
        (torch.tensor([0.0, 1e-7, r_top], dtype=F64), r_top * torch.rand(5, dtype=F64, generator=g))
    )
    phi = torch.rand(r.shape, dtype=F64, generator=g) * 2 * math.pi
    pixels = to_pixels((300.0, 310.0, 320.0, 240.0), r * torch.cos(phi), r * torch.sin(phi))
    pixels.requires_grad_(True)
    _, valid = spec.model.from_params(params.detach()).unproject(pixels.detach())
    assert valid.all()

    def unproject(pixels, params):
        return spec.model.from_params(params, check=False).unproject(pixels)[0]

    assert torch.autograd.gradcheck(unproject, (pixels, params), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_centre_has_the_identity_jacobian():
    """At the principal point every ray's derivative is the pinhole's: (1/f, 0, 0) per pixel."""
    for model, extra in ((KB4, T265_KB4[4:]), (RadTan, RADTAN_SPEC.euroc[4:])):
        camera = model(300.0, 310.0, 320.0, 240.0, *extra, dtype=F64)
        jacobian = torch.autograd.functional.jacobian(
            lambda p, camera=camera: camera.unproject(p)[0], torch.tensor([320.0, 240.0], dtype=F64)
        )
        expected = torch.tensor([[1 / 300, 0.0], [0.0, 1 / 310], [0.0, 0.0]], dtype=F64)
        torch.testing.assert_close(jacobian, expected, rtol=1e-12, atol=1e-15)
