"""Broadcasting and batching rules, dtype and device handling."""

import pytest
import torch

from models_spec import F64, SPEC_IDS, SPECS

B, N, H, W = 3, 5, 4, 6


def batch_of(spec, count=B, dtype=F64):
    """``count`` distinct cameras of the model around its reference calibration."""
    base = torch.tensor(spec.euroc, dtype=dtype)
    scale = torch.linspace(0.9, 1.1, count, dtype=dtype)[:, None]
    params = base * torch.cat(
        (scale.expand(count, 4), torch.ones(count, len(base) - 4, dtype=dtype)), 1
    )
    return spec.model.from_params(params)


def points_for(shape, dtype=F64, seed=0):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(*shape, 3, dtype=dtype, generator=g)
    points[..., 2] = points[..., 2].abs() + 0.5
    return points


def loop(camera, points, method):
    """The per-camera reference: each camera alone on its own slice."""
    outputs = [
        getattr(camera[i], method)(points[i] if points.shape[0] == len(camera) else points[0])
        for i in range(len(camera))
    ]
    return torch.stack([o[0] for o in outputs]), torch.stack([o[1] for o in outputs])


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_batch_of_cameras_with_batch_of_points(spec):
    camera = batch_of(spec)
    points = points_for((B, N))
    pixels, valid = camera.project(points)
    assert pixels.shape == (B, N, 2) and valid.shape == (B, N)
    expected, expected_valid = loop(camera, points, "project")
    torch.testing.assert_close(pixels, expected)
    assert torch.equal(valid, expected_valid)
    rays, ray_valid = camera.unproject(pixels)
    expected, expected_valid = loop(camera, pixels, "unproject")
    torch.testing.assert_close(rays, expected)
    assert torch.equal(ray_valid, expected_valid)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_one_camera_serves_a_batch_of_points(spec):
    camera = batch_of(spec)[1]
    assert camera.batch_shape == ()
    points = points_for((B, N))
    pixels, valid = camera.project(points)
    assert pixels.shape == (B, N, 2)
    torch.testing.assert_close(pixels[2], camera.project(points[2])[0])
    # a batch of one broadcasts the same way
    pixels_1, _ = batch_of(spec)[1:2].project(points)
    torch.testing.assert_close(pixels_1, pixels)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_batch_of_cameras_shares_one_point_set(spec):
    camera = batch_of(spec)
    points = points_for((N,))
    pixels, valid = camera.project(points)
    assert pixels.shape == (B, N, 2) and valid.shape == (B, N)
    for i in range(B):
        torch.testing.assert_close(pixels[i], camera[i].project(points)[0])
    # the same with an explicit leading 1
    torch.testing.assert_close(camera.project(points[None])[0], pixels)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_pixel_grids(spec):
    camera = batch_of(spec)
    v, u = torch.meshgrid(
        torch.linspace(0, 479, H, dtype=F64), torch.linspace(0, 751, W, dtype=F64), indexing="ij"
    )
    grid = torch.stack((u, v), -1)  # (H, W, 2)
    rays, valid = camera.unproject(grid.expand(B, H, W, 2))
    assert rays.shape == (B, H, W, 3) and valid.shape == (B, H, W)
    shared, shared_valid = camera.unproject(grid[None])
    torch.testing.assert_close(shared, rays)
    for i in range(B):
        torch.testing.assert_close(rays[i], camera[i].unproject(grid)[0])
    pixels, _ = camera.project(rays)
    torch.testing.assert_close(pixels[valid], grid.expand(B, H, W, 2)[valid])


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_two_batch_dims(spec):
    camera = spec.model.from_params(batch_of(spec, 6).params.reshape(2, 3, -1))
    points = points_for((2, 1, N))
    pixels, _ = camera.project(points)
    assert pixels.shape == (2, 3, N, 2)
    torch.testing.assert_close(pixels[1, 2], camera[1, 2].project(points[1, 0])[0])


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_batches_that_do_not_broadcast_are_refused(spec):
    camera = batch_of(spec)
    with pytest.raises(
        ValueError,
        match=r"points of shape \(4, 5, 3\) does not broadcast with the camera batch \(3,\)",
    ):
        camera.project(points_for((4, N)))
    with pytest.raises(ValueError, match="pixels of shape"):
        camera.unproject(torch.zeros(2, H, W, 2, dtype=F64))


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@pytest.mark.parametrize(
    ("camera_dtype", "input_dtype", "out_dtype"),
    [
        (torch.float32, torch.float32, torch.float32),
        (torch.float64, torch.float64, torch.float64),
        (torch.float64, torch.float32, torch.float64),
        (torch.float32, torch.float16, torch.float32),
        (torch.float16, torch.float16, torch.float16),
        (torch.bfloat16, torch.bfloat16, torch.bfloat16),
    ],
)
def test_dtypes(spec, camera_dtype, input_dtype, out_dtype):
    camera = batch_of(spec).to(camera_dtype)
    points = points_for((B, N)).to(input_dtype)
    pixels, valid = camera.project(points)
    rays, ray_valid = camera.unproject(pixels.to(input_dtype))
    assert pixels.dtype == out_dtype and rays.dtype == out_dtype
    assert valid.dtype == torch.bool and ray_valid.dtype == torch.bool
    assert torch.isfinite(pixels).all() and torch.isfinite(rays).all()
    # half precision is computed in float32: the result is float64's of the same (rounded)
    # camera, rounded once (Aria's RGB camera's strong radial terms, rounded to float16, move
    # its pixels by 3 px themselves)
    exact, _ = batch_of(spec).to(camera_dtype).to(F64).project(points.to(F64))
    tolerance = {torch.float16: 1.0, torch.bfloat16: 4.0}.get(out_dtype, 0.05)
    torch.testing.assert_close(pixels.to(F64), exact, atol=tolerance, rtol=1e-2)


def devices():
    yield "cpu"
    if torch.cuda.is_available():
        yield "cuda"


@pytest.mark.parametrize("device", list(devices()))
@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_device_is_kept(spec, device):
    camera = batch_of(spec).to(device)
    points = points_for((B, N)).to(device)
    pixels, valid = camera.project(points)
    rays, ray_valid = camera.unproject(pixels)
    for tensor in (pixels, valid, rays, ray_valid):
        assert tensor.device.type == device
    torch.testing.assert_close(pixels.cpu(), batch_of(spec).project(points.cpu())[0])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_device_mismatch_is_refused():
    camera = batch_of(SPECS[1]).to("cuda")
    with pytest.raises(ValueError, match="points is on cpu but the camera is on cuda"):
        camera.project(points_for((B, N)))


# torch.compile: tests/test_compile.py (every model, against eager, within rounding)
