"""View synthesis: identity, photometric agreement with the true depth and pose, masks, gradients."""

import pytest
import torch

from unicam import DS, UCM, Pinhole
from unicam.synthetic import reference_camera, render_sequence
from unicam.warp import OUTSIDE, pixel_grid, synthesize, warp_grid

MODELS = ["pinhole", "ucm", "eucm", "ds"]
SIZE = (96, 64)


@pytest.fixture(scope="module", params=MODELS)
def sequence(request):
    camera = reference_camera(request.param, SIZE).to(torch.float32)
    return render_sequence(camera, frames=3, seed=1, supersample=4)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kind", ["z", "range"])
def test_identity_pose_samples_the_pixel_centres(model, kind):
    camera = reference_camera(model, SIZE).to(torch.float32)
    g = torch.Generator().manual_seed(0)
    depth = torch.rand(2, 1, 64, 96, generator=g) * 3 + 0.5
    grid, valid = warp_grid(depth, torch.eye(4), camera, camera, kind=kind)
    pixels = pixel_grid(64, 96)
    expected = (2 * pixels + 1) / torch.tensor([96.0, 64.0]) - 1
    assert valid.shape == (2, 1, 64, 96) and valid.float().mean() > 0.95
    assert torch.allclose(grid[valid[:, 0]], expected.expand(2, -1, -1, -1)[valid[:, 0]], atol=1e-4)
    image = torch.rand(2, 3, 64, 96, generator=g)
    warped, _ = synthesize(image, depth, torch.eye(4), camera, camera, kind=kind)
    mask = valid.expand_as(image)
    assert torch.allclose(warped[mask], image[mask], atol=1e-4)


def test_true_depth_and_pose_reproduce_the_target(sequence):
    camera = sequence.camera
    target = 1
    for source in (0, 2):
        T = sequence.relative_pose(source, target).float()[None]
        warped, valid = synthesize(
            sequence.images[source : source + 1],
            sequence.depth[1:2],
            T,
            camera,
            camera,
            kind="range",
        )
        valid = valid & sequence.valid[1:2]
        assert valid.float().mean() > 0.9
        error = (warped - sequence.images[target : target + 1]).abs()[valid]
        # Bilinear resampling of a band-limited, supersampled image; the few large errors are
        # disocclusions at box edges.
        assert error.mean() < 0.015, (camera.name, source, error.mean())
        assert (error < 0.05).float().mean() > 0.97


def test_z_depth_matches_range_depth(sequence):
    camera = sequence.camera
    rays, _ = camera.unproject(pixel_grid(64, 96))
    z_depth = sequence.depth[1:2] * rays[..., 2]
    T = sequence.relative_pose(0, 1).float()[None]
    grid_r, valid_r = warp_grid(sequence.depth[1:2], T, camera, camera, kind="range")
    grid_z, valid_z = warp_grid(z_depth, T, camera, camera, kind="z")
    both = (valid_r & valid_z)[:, 0]
    assert both.float().mean() > 0.9
    assert torch.allclose(grid_r[both], grid_z[both], atol=1e-4)


def test_masks_cover_the_source_image_and_the_front():
    camera = Pinhole(50.0, 50.0, 47.5, 31.5, size=SIZE)
    depth = torch.full((1, 1, 64, 96), 2.0)
    # Shift the source camera 1 m to the right: the left part of the target leaves its image.
    T = torch.eye(4)
    T[0, 3] = -1.0
    grid, valid = warp_grid(depth, T, camera, camera)
    assert not valid[0, 0, :, :20].any() and valid[0, 0, :, 60:].all()
    assert (grid[~valid[:, 0]] == OUTSIDE).all()
    # Turned around, a pinhole sees nothing in front of it; zero or negative depth is invalid.
    back = torch.diag(torch.tensor([-1.0, 1.0, -1.0, 1.0]))
    assert not warp_grid(depth, back, camera, camera)[1].any()
    assert not warp_grid(-depth, torch.eye(4), camera, camera)[1].any()
    assert not warp_grid(depth * 0, torch.eye(4), camera, camera)[1].any()


def test_batched_cameras_of_different_models():
    target = UCM(
        torch.tensor([50.0, 55.0]), 50.0, 47.5, 31.5, alpha=torch.tensor([0.5, 0.6]), size=SIZE
    )
    source = DS(45.0, 45.0, 47.5, 31.5, xi=-0.1, alpha=0.55, size=(80, 60))
    generator = torch.Generator().manual_seed(1)
    depth = torch.rand(2, 1, 64, 96, generator=generator) + 1
    T = torch.eye(4).repeat(2, 1, 1)
    T[:, 0, 3] = 0.05
    grid, valid = warp_grid(depth, T, target, source, kind="range")
    assert grid.shape == (2, 64, 96, 2) and valid.shape == (2, 1, 64, 96)
    for b in range(2):
        g, v = warp_grid(depth[b : b + 1], T[b], target[b], source, kind="range")
        assert torch.equal(v, valid[b : b + 1]) and torch.allclose(g, grid[b : b + 1], atol=1e-5)
    images = torch.rand(2, 1, 60, 80, generator=generator)
    warped, _ = synthesize(images, depth, T, target, source, kind="range")
    assert warped.shape == (2, 1, 64, 96)


@pytest.mark.parametrize("kind", ["z", "range"])
def test_gradients_are_finite_everywhere(kind):
    # alpha near 1 (a small valid circle), depths of every sign, a pose that turns points
    # behind the source: every input, valid or not, gets a finite gradient.
    params = torch.tensor([[30.0, 30.0, 47.5, 31.5, 0.97], [40.0, 38.0, 40.0, 30.0, 0.3]])
    params.requires_grad_(True)
    camera = UCM.from_params(params, SIZE)
    g = torch.Generator().manual_seed(2)
    depth = (torch.randn(2, 1, 64, 96, generator=g) * 2).requires_grad_(True)
    T = torch.eye(4).repeat(2, 1, 1)
    T[1, :3, :3] = torch.diag(torch.tensor([-1.0, 1.0, -1.0]))
    T[:, :3, 3] = torch.tensor([0.3, -0.2, 0.5])
    T.requires_grad_(True)
    images = torch.rand(2, 3, 64, 96, generator=g)
    warped, valid = synthesize(images, depth, T, camera, camera, kind=kind)
    assert valid.any() and not valid.all()
    (warped * valid).sum().backward()
    for tensor in (params, depth, T):
        assert torch.isfinite(tensor.grad).all()
    assert params.grad.abs().sum() > 0


def test_bad_arguments():
    camera = Pinhole(50.0, 50.0, 47.5, 31.5, size=SIZE)
    with pytest.raises(ValueError, match="depth must have shape"):
        warp_grid(torch.ones(1, 64, 96), torch.eye(4), camera, camera)
    with pytest.raises(ValueError, match="T_src_tgt"):
        warp_grid(torch.ones(2, 1, 64, 96), torch.eye(4).repeat(3, 1, 1), camera, camera)
    with pytest.raises(ValueError, match="kind"):
        warp_grid(torch.ones(1, 1, 64, 96), torch.eye(4), camera, camera, kind="depth")
    batch = Pinhole(torch.tensor([50.0, 50.0, 50.0]), 50.0, 47.5, 31.5)
    with pytest.raises(ValueError, match="does not match depth batch"):
        warp_grid(torch.ones(2, 1, 64, 96), torch.eye(4), batch, camera)
