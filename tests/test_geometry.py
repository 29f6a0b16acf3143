"""unicam.geometry: rotations against scipy-free closed forms, pixel grids against numpy, and the
grid normalisation against grid_sample itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from unicam.geometry import OUTSIDE, pixel_grid, pixel_planes, so3_exp, so3_log, to_grid

F64 = torch.float64


@settings(max_examples=50)
@given(
    axis=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda a: sum(x * x for x in a) > 1e-6
    ),
    angle=st.one_of(
        st.floats(0.0, math.pi),
        st.sampled_from([0.0, 1e-12, 1e-5, math.pi - 1e-9, math.pi - 1e-4, 0.75 * math.pi]),
    ),
)
def test_so3_log_inverts_exp(axis, angle):
    axis = torch.tensor(axis, dtype=F64)
    omega = axis / axis.norm() * angle
    R = so3_exp(omega)
    # exp is a rotation: orthonormal, det 1, and turns its own axis into itself
    torch.testing.assert_close(R @ R.T, torch.eye(3, dtype=F64), atol=1e-14, rtol=0)
    assert abs(torch.linalg.det(R).item() - 1) < 1e-14
    back = so3_log(R)
    torch.testing.assert_close(so3_exp(back), R, atol=1e-14, rtol=0)
    assert back.norm().item() <= math.pi + 1e-12
    if angle < math.pi - 1e-6:  # at a half turn either sign is the same rotation
        torch.testing.assert_close(back, omega, atol=1e-12, rtol=0)


def test_so3_exp_against_rodrigues_and_batched():
    g = torch.Generator().manual_seed(0)
    omega = torch.randn(4, 5, 3, dtype=F64, generator=g)
    R = so3_exp(omega)
    assert R.shape == (4, 5, 3, 3)
    for w, r in zip(omega.reshape(-1, 3), R.reshape(-1, 3, 3), strict=True):
        theta = float(w.norm())
        k = (w / theta).numpy()
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        expected = np.eye(3) + math.sin(theta) * K + (1 - math.cos(theta)) * K @ K
        np.testing.assert_allclose(r.numpy(), expected, atol=1e-14)
    torch.testing.assert_close(
        so3_log(R), torch.where(omega.norm(dim=-1, keepdim=True) <= math.pi, omega, so3_log(R))
    )
    # gradients are finite at the identity
    zero = torch.zeros(3, dtype=F64, requires_grad=True)
    so3_exp(zero).sum().backward()
    assert torch.isfinite(zero.grad).all()


def test_so3_log_rejects_a_bad_shape():
    with pytest.raises(ValueError, match=r"R must have shape \(\*B, 3, 3\)"):
        so3_log(torch.zeros(3, 4))


@pytest.mark.parametrize(("height", "width", "step"), [(1, 1, 1), (3, 5, 1), (7, 4, 2), (5, 9, 4)])
def test_pixel_grid_is_numpys_meshgrid(height, width, step):
    v, u = np.meshgrid(np.arange(0, height, step), np.arange(0, width, step), indexing="ij")
    grid = pixel_grid(height, width, F64, step=step)
    np.testing.assert_array_equal(grid.numpy(), np.stack((u, v), -1))
    planes = pixel_planes(height, width, F64)
    flat = pixel_planes(height, width, F64, flat=True)
    full = pixel_grid(height, width, F64)
    for i in range(2):
        torch.testing.assert_close(planes[i], full[..., i], rtol=0, atol=0)
        torch.testing.assert_close(flat[i], full[..., i].reshape(-1), rtol=0, atol=0)
    with pytest.raises(ValueError, match="step must be a positive number"):
        pixel_grid(3, 3, step=0)


@pytest.mark.parametrize("size", [(1, 1), (2, 3), (5, 4), (64, 48)])
@pytest.mark.parametrize("mode", ["nearest", "bilinear", "bicubic"])
def test_to_grid_samples_pixel_centres_and_marks_invalid_outside(size, mode):
    """grid_sample (align_corners=False) at to_grid of a pixel centre reads that pixel; at an
    invalid entry it reads zero with zero padding, whatever the kernel and image size."""
    width, height = size
    image = torch.arange(1.0, width * height + 1, dtype=F64).reshape(1, 1, height, width)
    pixels = pixel_grid(height, width, F64)
    valid = torch.ones(height, width, dtype=torch.bool)
    valid[0, 0] = False
    grid = to_grid(pixels, valid, size)
    sampled = F.grid_sample(image, grid[None], mode=mode, align_corners=False)[0, 0]
    expected = torch.where(valid, image[0, 0], 0.0)
    torch.testing.assert_close(sampled, expected, atol=1e-12, rtol=0)
    assert (grid[0, 0] == OUTSIDE).all()
