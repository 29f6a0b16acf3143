"""The planar entry points, ``project_planes`` and ``unproject_planes``, are ``project`` and
``unproject`` on stacked coordinates: the same masks, values and gradients, for single cameras
and batches, every model, the whole float range; and the same input checks."""

from __future__ import annotations

import pytest
import torch

from domains import broadcast_margin
from models_spec import F64, SPEC_IDS, SPECS
from tolerances import assert_masks_agree, assert_within, rounding


def camera_batch(spec, count):
    params = torch.tensor(spec.euroc, dtype=F64)
    scale = torch.linspace(0.9, 1.1, count, dtype=F64)[:, None]
    return spec.model.from_params(torch.cat((params[:4] * scale, params[4:].expand(count, -1)), -1))


def data(shape, seed=0):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(*shape, 3, dtype=F64, generator=g)
    points[..., 2] += 1.0  # most in front, some behind, for both masks
    points[..., :4, :] *= torch.tensor([1e200, 1e-200, 1e30, 1e-30], dtype=F64)[:, None]
    pixels = torch.rand(*shape, 2, dtype=F64, generator=g) * torch.tensor([900.0, 600.0]) - 80
    pixels[..., 0, :] = torch.tensor([1e300, -3e299])  # a pixel far past far_radius
    return points, pixels


def agree(got, want, data, kind, spec, camera):
    (values, valid), (planes, got_valid) = want, got
    margin = broadcast_margin(kind, spec.name, camera.params, data)
    assert_masks_agree(got_valid, valid, margin, 16, F64, f"{spec.name} {kind} mask")
    both = (valid & got_valid)[..., None].expand_as(values)
    stacked = torch.stack(planes, -1)
    assert_within(stacked[both], values[both], rounding(values[both], 1, k=16, dtype=F64))


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@pytest.mark.parametrize(("batch", "shape"), [((), (500,)), ((3,), (3, 200)), ((3,), (200,))])
def test_planes_are_the_stacked_drivers(spec, batch, shape):
    camera = camera_batch(spec, batch[0]) if batch else spec.model(*spec.euroc, dtype=F64)
    points, pixels = data(shape)
    *uv, valid = camera.project_planes(*points.unbind(-1))
    agree((uv, valid), camera.project(points), points, "project", spec, camera)
    *xyz, valid = camera.unproject_planes(*pixels.unbind(-1))
    agree((xyz, valid), camera.unproject(pixels), pixels, "unproject", spec, camera)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_planes_have_the_stacked_gradients(spec):
    camera = spec.model(*spec.euroc, dtype=F64)
    points, pixels = data((50,), seed=1)
    for inputs, planar, stacked in (
        (points, camera.project_planes, camera.project),
        (pixels, camera.unproject_planes, camera.unproject),
    ):
        inputs = inputs[5:]  # ordinary magnitudes: gradients of comparable size
        leaf = inputs.clone().requires_grad_(True)
        *out, valid = planar(*leaf.unbind(-1))
        (grad_planes,) = torch.autograd.grad((torch.stack(out, -1) * valid[..., None]).sum(), leaf)
        leaf = inputs.clone().requires_grad_(True)
        out, valid_stacked = stacked(leaf)
        (grad_stacked,) = torch.autograd.grad((out * valid_stacked[..., None]).sum(), leaf)
        assert torch.isfinite(grad_planes).all()
        keep = valid & valid_stacked
        torch.testing.assert_close(grad_planes[keep], grad_stacked[keep], rtol=1e-9, atol=1e-12)


def test_planes_broadcast_and_keep_the_dtype():
    camera = SPECS[1].model(*SPECS[1].euroc)  # float32
    x = torch.zeros(4, 1, dtype=torch.float64)
    u, v, valid = camera.project_planes(x, torch.zeros(1, 5), torch.ones(()))
    assert u.shape == v.shape == valid.shape == (4, 5) and u.dtype == torch.float64
    half = torch.zeros(3, dtype=torch.float16)
    u, v, valid = camera.to(torch.float16).project_planes(half, half, half + 1)
    assert u.dtype == torch.float16 and torch.isfinite(u).all()


def test_planes_are_checked_by_name():
    camera = SPECS[0].model(*SPECS[0].euroc)
    with pytest.raises(TypeError, match="y must be a torch.Tensor"):
        camera.project_planes(torch.zeros(3), [0.0, 0.0, 0.0], torch.ones(3))
    with pytest.raises(TypeError, match="v must be a floating tensor"):
        camera.unproject_planes(torch.zeros(3), torch.zeros(3, dtype=torch.int64))
    with pytest.raises(ValueError, match="points planes do not broadcast: x=\\(3,\\), y=\\(4,\\)"):
        camera.project_planes(torch.zeros(3), torch.zeros(4), torch.ones(3))
    batch = camera_batch(SPECS[0], 3)
    with pytest.raises(ValueError, match="does not broadcast with the camera batch"):
        batch.unproject_planes(torch.zeros(2, 7), torch.zeros(2, 7))
