"""Exact identities between models, and OpenCV's omnidir (Mei) model as an outside oracle."""

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from models_spec import F64, linear_params
from unicam import DS, EUCM, UCM, Pinhole

cv2 = pytest.importorskip("cv2")

seeds = st.integers(0, 2**31 - 1)


def sample(seed, count=400):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(count, 3, dtype=F64, generator=g)
    pixels = torch.rand(count, 2, dtype=F64, generator=g) * torch.tensor([900.0, 700.0]) - 100.0
    return points, pixels


def assert_same(a, b, points, pixels):
    pa, va = a.project(points)
    pb, vb = b.project(points)
    assert torch.equal(va, vb)
    torch.testing.assert_close(pa[va], pb[vb], rtol=1e-12, atol=1e-9)
    ra, wa = a.unproject(pixels)
    rb, wb = b.unproject(pixels)
    assert torch.equal(wa, wb)
    torch.testing.assert_close(ra[wa], rb[wb], rtol=1e-12, atol=1e-12)


@given(linear=linear_params, seed=seeds)
def test_ucm_with_alpha_zero_is_the_pinhole(linear, seed):
    assert_same(UCM(*linear, 0.0, dtype=F64), Pinhole(*linear, dtype=F64), *sample(seed))


@given(linear=linear_params, alpha=st.floats(0.0, 1.0), seed=seeds)
def test_eucm_with_beta_one_is_ucm(linear, alpha, seed):
    assert_same(EUCM(*linear, alpha, 1.0, dtype=F64), UCM(*linear, alpha, dtype=F64), *sample(seed))


@given(linear=linear_params, alpha=st.floats(0.0, 1.0), seed=seeds)
def test_ds_with_xi_zero_is_ucm(linear, alpha, seed):
    assert_same(DS(*linear, 0.0, alpha, dtype=F64), UCM(*linear, alpha, dtype=F64), *sample(seed))


def omnidir_project(points, gamma_x, gamma_y, cx, cy, xi):
    K = np.array([[gamma_x, 0.0, cx], [0.0, gamma_y, cy], [0.0, 0.0, 1.0]])
    out, _ = cv2.omnidir.projectPoints(
        points.numpy().reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, float(xi), np.zeros((1, 4))
    )
    return torch.from_numpy(out.reshape(-1, 2))


def omnidir_undistort(pixels, gamma_x, gamma_y, cx, cy, xi, R):
    K = np.array([[gamma_x, 0.0, cx], [0.0, gamma_y, cy], [0.0, 0.0, 1.0]])
    out = cv2.omnidir.undistortPoints(
        pixels.numpy().reshape(-1, 1, 2), K, np.zeros((1, 4)), np.array([[float(xi)]]), R
    )
    return torch.from_numpy(out.reshape(-1, 2))


# alpha near 1 means xi = alpha / (1 - alpha) -> infinity in Mei's form; stop at 0.95 (xi = 19).
alphas = st.floats(0.0, 0.95)


@given(linear=linear_params, alpha=alphas, seed=seeds)
def test_ucm_projection_matches_opencv_omnidir(linear, alpha, seed):
    fx, fy, cx, cy = linear
    camera = UCM(fx, fy, cx, cy, alpha, dtype=F64)
    points, _ = sample(seed)
    pixels, valid = camera.project(points)
    xi = alpha / (1 - alpha)
    expected = omnidir_project(points[valid], fx / (1 - alpha), fy / (1 - alpha), cx, cy, xi)
    torch.testing.assert_close(pixels[valid], expected, rtol=1e-9, atol=1e-6)


@given(linear=linear_params, alpha=alphas, seed=seeds)
def test_ucm_unprojection_matches_opencv_omnidir(linear, alpha, seed):
    """OpenCV's undistortPoints returns the rotated ray in perspective coordinates x/z."""
    fx, fy, cx, cy = linear
    camera = UCM(fx, fy, cx, cy, alpha, dtype=F64)
    g = torch.Generator().manual_seed(seed)
    normalised = torch.rand(400, 2, dtype=F64, generator=g) * 1.4 - 0.7  # r < 1 <= r_max
    pixels = normalised * torch.tensor([fx, fy], dtype=F64) + torch.tensor([cx, cy], dtype=F64)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    R, _ = cv2.Rodrigues(np.array([0.05, -0.1, 0.02]))
    xi = alpha / (1 - alpha)
    expected = omnidir_undistort(pixels[valid], fx / (1 - alpha), fy / (1 - alpha), cx, cy, xi, R)
    turned = rays[valid] @ torch.from_numpy(R).T
    keep = turned[:, 2] > 0.1  # where x/z is well conditioned
    assert keep.sum() > 200
    torch.testing.assert_close(
        turned[keep, :2] / turned[keep, 2:], expected[keep], rtol=1e-8, atol=1e-8
    )


@given(linear=linear_params, alpha=alphas, seed=seeds)
def test_ucm_rays_project_back_through_opencv(linear, alpha, seed):
    fx, fy, cx, cy = linear
    camera = UCM(fx, fy, cx, cy, alpha, dtype=F64)
    _, pixels = sample(seed)
    rays, valid = camera.unproject(pixels)
    xi = alpha / (1 - alpha)
    again = omnidir_project(rays[valid], fx / (1 - alpha), fy / (1 - alpha), cx, cy, xi)
    torch.testing.assert_close(again, pixels[valid], rtol=0, atol=1e-6)


@given(linear=linear_params, xi=st.floats(0.0, 1.0), seed=seeds)
def test_ds_with_alpha_zero_is_mei_in_opencv(linear, xi, seed):
    """design.md: DS(alpha = 0) == Mei(xi) with focal f."""
    fx, fy, cx, cy = linear
    camera = DS(fx, fy, cx, cy, xi, 0.0, dtype=F64)
    points, _ = sample(seed)
    pixels, valid = camera.project(points)
    expected = omnidir_project(points[valid], fx, fy, cx, cy, xi)
    torch.testing.assert_close(pixels[valid], expected, rtol=1e-9, atol=1e-6)


def test_opencv_projects_the_euroc_rays_back():
    """The EuRoC-sized UCM of the Fang et al. paper, at 384 x 256, through OpenCV."""
    fx, fy, cx, cy, alpha = 235.4, 245.1, 186.5, 132.6, 0.650
    camera = UCM(fx, fy, cx, cy, alpha, dtype=F64)
    u, v = torch.meshgrid(torch.arange(384.0), torch.arange(256.0), indexing="xy")
    pixels = torch.stack((u, v), -1).reshape(-1, 2)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    again = omnidir_project(rays, fx / (1 - alpha), fy / (1 - alpha), cx, cy, alpha / (1 - alpha))
    assert (again - pixels).abs().max() < 1e-8
