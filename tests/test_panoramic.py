"""The panoramic destinations (equirectangular, cylindrical): round trips, domains, finiteness."""

import math

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from unicam.models.cylindrical import Cylindrical
from unicam.models.equirectangular import Equirectangular

F64 = torch.float64
seeds = st.integers(0, 2**31 - 1)


@given(seed=seeds)
def test_equirectangular_round_trips_over_the_sphere(seed):
    pano = Equirectangular.full((720, 360), dtype=F64)
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(500, 3, dtype=F64, generator=g) * 3
    pixels, valid = pano.project(points)
    assert valid.all()
    assert pano.in_image(pixels).all(), "the full panorama holds every direction"
    rays, ray_valid = pano.unproject(pixels)
    assert ray_valid.all()
    torch.testing.assert_close(rays, points / points.norm(dim=-1, keepdim=True), atol=1e-12, rtol=0)
    # pixel side: everything inside the image, away from the seam at longitude +-pi
    grid = torch.rand(500, 2, dtype=F64, generator=g) * torch.tensor([718.0, 359.0]) + torch.tensor(
        [0.5, -0.5]
    )
    rays, ray_valid = pano.unproject(grid)
    assert ray_valid.all()
    again, _ = pano.project(rays)
    torch.testing.assert_close(again, grid, atol=1e-9, rtol=0)


def test_equirectangular_matches_the_published_convention():
    """dscamera: column u has longitude -pi + (u + 0.5) 2 pi / W, row v latitude
    -pi/2 + (v + 0.5) pi / H, and the ray is (sin lon cos lat, sin lat, cos lon cos lat)."""
    W, H = 512, 256
    pano = Equirectangular.full((W, H), dtype=F64)
    u, v = (
        torch.tensor([0.0, 100.0, 511.0], dtype=F64),
        torch.tensor([0.0, 200.0, 255.0], dtype=F64),
    )
    lon, lat = -math.pi + (u + 0.5) * 2 * math.pi / W, -math.pi / 2 + (v + 0.5) * math.pi / H
    expected = torch.stack(
        (torch.sin(lon) * torch.cos(lat), torch.sin(lat), torch.cos(lon) * torch.cos(lat)), -1
    )
    rays, valid = pano.unproject(torch.stack((u, v), -1))
    assert valid.all()
    torch.testing.assert_close(rays, expected)
    _, valid = pano.unproject(torch.tensor([[-1.0, 10.0], [10.0, 256.0]], dtype=F64))
    assert not valid.any(), "outside [-pi, pi] x [-pi/2, pi/2]"


@given(seed=seeds)
def test_cylindrical_round_trips_and_keeps_vertical_lines(seed):
    cylinder = Cylindrical(100.0, 120.0, 320.0, 240.0, dtype=F64)
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(500, 3, dtype=F64, generator=g)
    pixels, valid = cylinder.project(points)
    rays, ray_valid = cylinder.unproject(pixels[valid])
    assert ray_valid.all()
    torch.testing.assert_close(
        rays, points[valid] / points[valid].norm(dim=-1, keepdim=True), atol=1e-10, rtol=0
    )
    # a vertical line (x, t, z) for any t lands in one column
    t = torch.linspace(-5, 5, 11, dtype=F64)
    line = torch.stack((torch.full_like(t, 0.7), t, torch.full_like(t, 1.3)), -1)
    columns, _ = cylinder.project(line)
    torch.testing.assert_close(columns[:, 0], columns[:1, 0].expand(11))


@pytest.mark.parametrize(
    "camera",
    [Equirectangular.full((64, 32), dtype=F64), Cylindrical(10.0, 10.0, 32.0, 16.0, dtype=F64)],
)
def test_poles_origin_and_seam_are_finite(camera):
    points = torch.tensor(
        [
            [0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -2.0, 0.0],
            [0.0, 0.0, -1.0],
            [-1e-30, 0.0, -1.0],
            [1.0, 1.0, 1.0],
        ],
        dtype=F64,
        requires_grad=True,
    )
    pixels, valid = camera.project(points)
    assert not valid[0]
    assert valid[-1]
    loss = torch.where(valid[:, None], pixels, 0).sum() + pixels.sum()
    (grad,) = torch.autograd.grad(loss, points)
    assert torch.isfinite(pixels).all() and torch.isfinite(grad).all()
    pixel_in = torch.tensor([[1e6, 0.0], [32.0, 16.0]], dtype=F64, requires_grad=True)
    rays, valid = camera.unproject(pixel_in)
    assert valid.tolist() == [False, True]
    (grad,) = torch.autograd.grad(rays.sum(), pixel_in)
    assert torch.isfinite(grad).all()
