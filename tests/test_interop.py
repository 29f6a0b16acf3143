"""kornia interop: unicam cameras to kornia's and back, projected by kornia itself."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import unicam
from unicam import KB4, Pinhole, RadTan
from unicam.interop import from_kornia, to_kornia, to_kornia_pinhole

kornia = pytest.importorskip("kornia")
from kornia.geometry.vector import Vector3  # noqa: E402
from kornia.image import ImageSize  # noqa: E402

F64 = torch.float64


def _points(n: int = 200, half_angle: float = 1.0) -> torch.Tensor:
    generator = torch.Generator().manual_seed(0)
    theta = half_angle * torch.rand(n, generator=generator, dtype=F64).sqrt()
    phi = 2 * torch.pi * torch.rand(n, generator=generator, dtype=F64)
    depth = 0.5 + 4 * torch.rand(n, generator=generator, dtype=F64)
    rays = torch.stack([theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()], -1)
    return rays * depth[:, None]


focal = st.floats(100, 1000)
centre = st.floats(100, 500)
small = st.floats(-0.05, 0.05)


@settings(max_examples=20)
@given(focal, focal, centre, centre, st.floats(-0.3, 0.3), st.floats(-0.1, 0.1), small, small)
def test_radtan_projects_as_kornia_brown_conrady(fx, fy, cx, cy, k1, k2, p1, p2):
    camera = RadTan(fx, fy, cx, cy, k1, k2, p1 / 10, p2 / 10, size=(640, 480), dtype=F64)
    model = to_kornia(camera)
    assert type(model).__name__ == "BrownConradyModel" and model.image_size.width == 640
    points = _points(half_angle=0.6)
    mine, valid = camera.project(points)
    theirs = model.project(Vector3(points)).data
    torch.testing.assert_close(mine[valid], theirs[valid], rtol=0, atol=1e-9)
    back = from_kornia(model)
    assert (
        type(back) is RadTan
        and torch.equal(back.params, camera.params)
        and back.size == camera.size
    )


@settings(max_examples=20)
@given(focal, focal, centre, centre, small, small, small, small)
def test_kb4_projects_as_kornia_kannala_brandt(fx, fy, cx, cy, k1, k2, k3, k4):
    camera = KB4(fx, fy, cx, cy, k1, k2, k3, k4, size=(512, 512), dtype=F64)
    model = to_kornia(camera)
    points = _points(half_angle=1.4)  # kornia's theta = atan(r): in front of the camera
    mine, valid = camera.project(points)
    theirs = model.project(Vector3(points)).data
    torch.testing.assert_close(mine[valid], theirs[valid], rtol=0, atol=1e-9)
    back = from_kornia(model)
    assert type(back) is KB4 and torch.equal(back.params, camera.params)


def test_pinhole_both_kornia_cameras_and_batches():
    params = [[458.654, 457.296, 367.215, 248.375], [300.0, 310.0, 320.5, 240.25]]
    cameras = Pinhole.from_params(torch.tensor(params, dtype=F64), (752, 480))
    points = _points()
    mine, _ = cameras.project(points[None].expand(2, -1, -1))
    # kornia.geometry.camera.PinholeCamera, extrinsics the identity
    pinhole = to_kornia_pinhole(cameras)
    theirs = pinhole.project(points[None].expand(2, -1, -1))
    torch.testing.assert_close(mine, theirs, rtol=0, atol=1e-9)
    assert pinhole.height.tolist() == [480, 480] and pinhole.width.tolist() == [752, 752]
    back = from_kornia(pinhole)
    assert (
        back.batch_shape == (2,)
        and torch.equal(back.params, cameras.params)
        and back.size == (752, 480)
    )
    # kornia.sensors.camera.PinholeModel (kornia's sensors project one camera at a time)
    for index in range(2):
        model = to_kornia(cameras[index])
        theirs = model.project(Vector3(points)).data
        torch.testing.assert_close(mine[index], theirs, rtol=0, atol=1e-9)
        assert torch.equal(from_kornia(model).params, cameras.params[index])


def test_refusals_name_what_is_missing():
    with pytest.raises(ValueError, match=r"UCM \('ucm'\) has no kornia.sensors.camera model"):
        to_kornia(unicam.UCM(300, 300, 320, 240, 0.6, size=(640, 480)))
    with pytest.raises(ValueError, match="no image size"):
        to_kornia(Pinhole(300, 300, 320, 240))
    with pytest.raises(ValueError, match="PinholeCamera holds a Pinhole, got KB4"):
        to_kornia_pinhole(KB4(300, 300, 320, 240, 0, 0, 0, 0, size=(640, 480)))
    ortho = kornia.sensors.camera.Orthographic(
        ImageSize(480, 640), torch.tensor([1.0, 1.0, 0.0, 0.0])
    )
    with pytest.raises(ValueError, match="Orthographic has no unicam model"):
        from_kornia(ortho)
    k = torch.eye(4)[None].clone()
    k[0, 0, 1] = 0.5
    skewed = kornia.geometry.camera.PinholeCamera(
        k, torch.eye(4)[None], torch.tensor([480.0]), torch.tensor([640.0])
    )
    with pytest.raises(ValueError, match="skew"):
        from_kornia(skewed)


def test_opencv_model_projects_as_kornia_brown_conrady():
    params = torch.tensor(
        [500.0, 501, 320, 240, 0.1, 0.01, 1e-3, -2e-3, 0.001, 0.05, 0.002, 1e-4], dtype=F64
    )
    model = kornia.sensors.camera.BrownConradyModel(ImageSize(480, 640), params)
    camera = from_kornia(model)
    assert camera.name == "opencv"
    points = _points(half_angle=0.6)
    mine, valid = camera.project(points)
    torch.testing.assert_close(
        mine[valid], model.project(Vector3(points)).data[valid], rtol=0, atol=1e-9
    )
    assert torch.equal(to_kornia(camera).params, params)
