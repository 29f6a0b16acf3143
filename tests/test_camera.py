"""Construction, parameter access, image-plane transforms and depth helpers."""

import math

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from models_spec import F64, SPEC_IDS, SPECS, directions
from unicam import EUCM, UCM, Pinhole

seeds = st.integers(0, 2**31 - 1)


def reference(spec, dtype=F64):
    return spec.model(*spec.euroc, size=(752, 480), dtype=dtype)


def some_points(seed, count=200):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(count, 3, dtype=F64, generator=g)
    points[:, 2] = points[:, 2].abs() + 0.3
    return points


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_named_values_positional_values_and_params_agree(spec):
    named = spec.model(**dict(zip(spec.model.param_names, spec.euroc, strict=True)), dtype=F64)
    positional = spec.model(*spec.euroc, dtype=F64)
    tensor = spec.model.from_params(torch.tensor(spec.euroc, dtype=F64))
    assert named.allclose(positional) and named.allclose(tensor)
    assert named.params.tolist() == list(spec.euroc)
    for i, name in enumerate(spec.model.param_names):
        assert getattr(named, name).item() == spec.euroc[i]


def test_tensor_values_broadcast_to_a_batch():
    camera = UCM(torch.tensor([300.0, 400.0]), 310.0, 320.0, 240.0, torch.tensor([[0.1], [0.6]]))
    assert camera.batch_shape == (2, 2)
    assert camera.params[1, 0].tolist() == pytest.approx([300.0, 310.0, 320.0, 240.0, 0.6])
    assert camera.dtype == torch.float32


def test_dtype_follows_tensor_arguments_and_can_be_asked_for():
    assert Pinhole(torch.tensor(300.0, dtype=F64), 300.0, 0.0, 0.0).dtype == F64
    assert Pinhole(300.0, 300.0, 0.0, 0.0, dtype=F64).dtype == F64
    assert Pinhole(300, 300, 0, 0).dtype == torch.get_default_dtype()


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_from_params_keeps_the_autograd_graph(spec):
    params = torch.tensor(spec.euroc, dtype=F64, requires_grad=True)
    pixels, _ = spec.model.from_params(params * 1.0).project(
        torch.tensor([0.3, -0.2, 1.0], dtype=F64)
    )
    pixels.sum().backward()
    assert params.grad is not None and params.grad[:4].abs().sum() > 0


def test_indexing_slicing_and_masks():
    params = torch.stack(
        [torch.tensor([300.0 + i, 310.0, 320.0, 240.0, 0.1 * i]) for i in range(6)]
    )
    cameras = UCM.from_params(params, size=(640, 480))
    assert len(cameras) == 6
    assert cameras[2].allclose(UCM(302.0, 310.0, 320.0, 240.0, 0.2, size=(640, 480)))
    assert cameras[1:4].batch_shape == (3,)
    assert torch.equal(cameras[1:4].params, params[1:4])
    assert torch.equal(cameras[torch.tensor([True, False] * 3)].params, params[::2])
    grid = UCM.from_params(params.reshape(2, 3, 5))
    assert torch.equal(grid[1, 2].params, params[5])
    assert torch.equal(grid[:, 0].params, params[[0, 3]])
    assert torch.equal(grid[..., 1].params, params[[1, 4]])


def test_allclose_is_a_tolerance_equality():
    a = EUCM(460.0, 459.0, 365.0, 249.0, 0.59, 1.13, size=(752, 480))
    assert a.allclose(EUCM(460.0 + 1e-4, 459.0, 365.0, 249.0, 0.59, 1.13, size=(752, 480)))
    assert not a.allclose(EUCM(460.1, 459.0, 365.0, 249.0, 0.59, 1.13, size=(752, 480)))
    assert not a.allclose(a.with_size((384, 256)))
    assert not a.allclose(UCM(460.0, 459.0, 365.0, 249.0, 0.59, size=(752, 480)))
    assert a.allclose(a.to(F64))


def test_repr_is_readable():
    camera = EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.59, beta=1.13, size=(752, 480))
    assert (
        repr(camera)
        == "EUCM(fx=460.76, fy=459.41, cx=365.89, cy=249.33, alpha=0.59, beta=1.13, size=(752, 480))"
    )
    batch = UCM.from_params(torch.tensor([[300.0, 300.0, 320.0, 240.0, 0.5]] * 6, dtype=F64))
    assert repr(batch).startswith("UCM(batch_shape=(6,), fx=[300, 300, 300, 300, ...], ")
    assert repr(batch).endswith("dtype=torch.float64)")


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(seed=seeds, factor=st.sampled_from([0.5, 2.0, (0.5, 0.25), (384 / 752, 256 / 480)]))
def test_scaling_follows_the_pixel_centre_convention(spec, seed, factor):
    """Resizing the image maps a pixel u to s (u + 0.5) - 0.5; the scaled camera agrees."""
    camera = reference(spec)
    sx, sy = (factor, factor) if isinstance(factor, float) else factor
    scaled = camera.resize((round(752 * sx), round(480 * sy)))
    points = some_points(seed)
    pixels, valid = camera.project(points)
    expected = (pixels + 0.5) * torch.tensor([sx, sy], dtype=F64) - 0.5
    got, got_valid = scaled.project(points)
    assert torch.equal(valid, got_valid)
    torch.testing.assert_close(got[valid], expected[valid])
    if isinstance(factor, float):
        assert camera.scale(factor).allclose(scaled)


def test_resize_to_the_paper_resolution():
    """design.md: Fang et al. train at 384 x 256, a resize (not a crop) of 752 x 480."""
    camera = EUCM(460.0, 459.0, 375.5, 239.5, 0.59, 1.13, size=(752, 480)).resize((384, 256))
    fx, fy, cx, cy = camera.params[:4].tolist()
    assert fx == pytest.approx(460.0 * 384 / 752) and fy == pytest.approx(459.0 * 256 / 480)
    # the centre of the full image stays the centre of the resized one
    assert cx == pytest.approx((384 - 1) / 2) and cy == pytest.approx((256 - 1) / 2)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_crop_shifts_pixels(spec):
    camera = reference(spec)
    cropped = camera.crop((100, 40), (500, 400))
    assert cropped.size == (500, 400)
    points = some_points(0)
    pixels, valid = camera.project(points)
    got, _ = cropped.project(points)
    torch.testing.assert_close(got[valid], pixels[valid] - torch.tensor([100.0, 40.0], dtype=F64))
    assert camera.crop((100, 40)).size == (652, 440)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_flip_mirrors_the_image(spec):
    """The flipped camera sees the mirrored point where the mirrored image has the pixel."""
    camera = reference(spec)
    points = some_points(1)
    pixels, valid = camera.project(points)
    mirrored = points * torch.tensor([-1.0, 1.0, 1.0], dtype=F64)
    got, got_valid = camera.flip().project(mirrored)
    assert torch.equal(valid, got_valid)
    torch.testing.assert_close(got[valid, 0], 751 - pixels[valid, 0])
    torch.testing.assert_close(got[valid, 1], pixels[valid, 1])
    got, _ = camera.flip(axis="y").project(points * torch.tensor([1.0, -1.0, 1.0], dtype=F64))
    torch.testing.assert_close(got[valid, 1], 479 - pixels[valid, 1])
    assert camera.flip().flip().allclose(camera)


def test_in_image_uses_the_pixel_edges():
    camera = Pinhole(300.0, 300.0, 319.5, 239.5, size=(640, 480))
    pixels = torch.tensor(
        [[-0.5, -0.5], [639.5, 479.5], [-0.51, 0.0], [0.0, 479.51], [320.0, 240.0]]
    )
    assert camera.in_image(pixels).tolist() == [True, True, False, False, True]
    assert camera.in_image(pixels, margin=0.5).tolist() == [False, False, False, False, True]
    assert camera.in_image(pixels, size=(320, 240)).tolist() == [True, False, False, False, False]


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(seed=seeds)
def test_depth_round_trips(spec, seed):
    camera = reference(spec)
    points = some_points(seed)
    for kind in ("z", "range"):
        pixels, depth, valid = camera.project_depth(points, kind=kind)
        expected = points[:, 2] if kind == "z" else points.norm(dim=-1)
        torch.testing.assert_close(depth, expected)
        back, back_valid = camera.unproject_depth(pixels, depth, kind=kind)
        assert back_valid[valid].all()
        torch.testing.assert_close(back[valid], points[valid])


def test_range_depth_works_past_ninety_degrees_and_z_depth_refuses():
    camera = UCM(300.0, 300.0, 320.0, 240.0, 0.8, dtype=F64)
    theta = torch.deg2rad(torch.tensor([30.0, 95.0, 100.0], dtype=F64))  # the domain: 104.5
    points = directions(theta, torch.zeros_like(theta)) * 3.0
    pixels, depth, valid = camera.project_depth(points, kind="range")
    assert valid.all()
    back, back_valid = camera.unproject_depth(pixels, depth, kind="range")
    assert back_valid.all()
    torch.testing.assert_close(back, points)
    _, _, z_valid = camera.project_depth(points, kind="z")
    assert z_valid.tolist() == [True, False, False]
    back, back_valid = camera.unproject_depth(pixels, torch.ones(3, dtype=F64), kind="z")
    assert back_valid.tolist() == [True, False, False]
    assert torch.isfinite(back).all()


def test_depth_shapes_broadcast_with_the_camera_batch():
    cameras = UCM.from_params(
        torch.tensor([[300.0, 300.0, 320.0, 240.0, a] for a in (0.2, 0.6)], dtype=F64)
    )
    pixels = torch.rand(4, 5, 2, dtype=F64, generator=torch.Generator().manual_seed(2)) * 600
    # (1, 4, 5, 2): one grid for both cameras; (2, 4, 5) depths, one map per camera
    depth = torch.stack((torch.full((4, 5), 2.0), torch.full((4, 5), 3.0))).to(F64)
    points, valid = cameras.unproject_depth(pixels[None], depth)
    assert points.shape == (2, 4, 5, 3) and valid.shape == (2, 4, 5)
    torch.testing.assert_close(points[..., 2][valid], depth[valid])
    # (5, 2): a flat pixel set shared by both cameras
    points, valid = cameras.unproject_depth(pixels[0], torch.tensor(2.0, dtype=F64))
    assert points.shape == (2, 5, 3)


def test_pinhole_field_of_view_matches_the_closed_form():
    camera = Pinhole(300.0, 200.0, 319.5, 239.5, size=(640, 480))
    fov = camera.fov()
    assert fov[0].item() == pytest.approx(2 * math.degrees(math.atan(320 / 300)), abs=1e-3)
    assert fov[1].item() == pytest.approx(2 * math.degrees(math.atan(240 / 200)), abs=1e-3)
    diagonal = 2 * math.degrees(math.atan(math.hypot(320 / 300, 240 / 200)))
    assert fov[2].item() == pytest.approx(diagonal, abs=1e-3)


def test_field_of_view_past_180_degrees_stops_at_the_domain():
    """A UCM with alpha = 0.8 sees 2 acos(-(1 - a) / a) = 208.96 degrees; a large image shows it all."""
    camera = UCM(100.0, 100.0, 999.5, 999.5, 0.8, size=(2000, 2000))
    expected = 2 * math.degrees(math.acos(-0.25))
    assert camera.fov()[0].item() == pytest.approx(expected, abs=0.1)
    batch = UCM.from_params(
        torch.tensor([[100.0, 100.0, 999.5, 999.5, 0.8], [1000.0, 1000.0, 999.5, 999.5, 0.0]]),
        size=(2000, 2000),
    )
    assert batch.fov().shape == (2, 3)


def test_K_is_the_linear_part():
    camera = EUCM(torch.tensor([460.0, 230.0]), 459.0, 365.0, 249.0, 0.59, 1.13)
    K = camera.K
    assert K.shape == (2, 3, 3)
    assert K[1].tolist() == [[230.0, 0.0, 365.0], [0.0, 459.0, 249.0], [0.0, 0.0, 1.0]]
