"""The CPU eager path's shortcuts (unicam/fastpath.py) give what plain torch ops give: chunked
evaluation of large inputs the same masks and values to the last bit of a transcendental
function, the column-by-column outputs the same values and gradients as torch.stack. The
chunk size is lowered so that small inputs take the path.

Marked ``isa``: the vectorised and scalar kernels these compare differ by instruction set, so
dev.py test runs them again under ATEN_CPU_CAPABILITY=avx2 and =default."""

from __future__ import annotations

import pytest
import torch

import unicam.fastpath as fastpath
from domains import broadcast_margin
from models_spec import F64, SPEC_IDS, SPECS
from tolerances import assert_masks_agree, assert_within, rounding

pytestmark = pytest.mark.isa


def camera_batch(spec, count, dtype=F64):
    params = torch.tensor(spec.euroc, dtype=dtype)
    scale = torch.linspace(0.9, 1.1, count, dtype=dtype)[:, None]
    linear = params[:4] * scale
    return spec.model.from_params(torch.cat((linear, params[4:].expand(count, -1)), -1))


def points_and_pixels(shape, dtype=F64, seed=0):
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(*shape, 3, dtype=dtype, generator=g)
    points[..., 2] += 1.5  # most in front, some behind, for both masks
    pixels = torch.rand(*shape, 2, dtype=dtype, generator=g) * torch.tensor([900.0, 600.0]) - 80
    return points, pixels


CASES = [
    # (camera batch, point shape): one camera, per-camera points, shared points, image grids
    ((), (1000,)),
    ((3,), (3, 400)),
    ((3,), (400,)),
    ((), (37, 41)),
    ((2,), (2, 23, 31)),
    ((2,), (1, 23, 31)),
]


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@pytest.mark.parametrize(("batch", "shape"), CASES, ids=[f"{b}-{s}" for b, s in CASES])
def test_chunked_evaluation_gives_the_same_results(spec, batch, shape, monkeypatch):
    camera = camera_batch(spec, batch[0]) if batch else spec.model(*spec.euroc, dtype=F64)
    points, pixels = points_and_pixels(shape)
    with torch.no_grad():
        whole = camera.project(points), camera.unproject(pixels)
        monkeypatch.setattr(fastpath, "CHUNK", 64)
        assert fastpath._chunk_plan(points, camera.params.reshape(*batch, *[1] * len(shape), -1))
        pieces = camera.project(points), camera.unproject(pixels)
    inputs = ((points, "project"), (pixels, "unproject"))
    for (values, valid), (got, got_valid), (data, kind) in zip(whole, pieces, inputs, strict=True):
        # ATen's vectorised and scalar atan2 / sin differ in the last bit and chunks move the
        # tail: a mask may differ within a few roundings of its boundary, a value by a few
        # roundings of its size (float64)
        margin = broadcast_margin(kind, spec.name, camera.params, data)
        assert_masks_agree(got_valid, valid, margin, 64, F64, f"{spec.name} {kind} mask")
        agree = (valid == got_valid)[..., None].expand_as(got)
        assert_within(got[agree], values[agree], rounding(values[agree], 1, k=64, dtype=F64))


def test_no_chunks_for_small_inputs_or_gradients(monkeypatch):
    spec = SPECS[1]
    camera = spec.model(*spec.euroc, dtype=F64)
    points, _ = points_and_pixels((1000,))
    assert fastpath._chunk_plan(points, camera.params[None]) is None
    monkeypatch.setattr(fastpath, "CHUNK", 64)
    assert fastpath._chunk_plan(points, camera.params[None]) is not None
    calls = []
    monkeypatch.setattr(fastpath, "_pieces", lambda *args: calls.append(args))
    camera.project(points.requires_grad_(True))
    assert not calls, "with gradients the input is evaluated whole"


@pytest.mark.parametrize("dtype", [torch.float64, torch.float16])
def test_pixels_and_interleave_match_torch_stack(dtype):
    g = torch.Generator().manual_seed(3)
    mx, my = (torch.randn(4, 5, dtype=F64, generator=g, requires_grad=True) for _ in range(2))
    f = [torch.rand(4, 1, dtype=F64, generator=g).requires_grad_(True) for _ in range(2)]
    c = [torch.rand(1, dtype=F64, generator=g).requires_grad_(True) for _ in range(2)]
    grad = torch.randn(4, 5, 2, dtype=F64, generator=g).to(dtype)
    ours = fastpath.pixels_from(mx, my, f, c, dtype)
    plain = torch.stack((f[0] * mx + c[0], f[1] * my + c[1]), -1).to(dtype)
    # Bit for bit: both sides are ATen's own elementwise mul and add (exactly rounded on any
    # instruction set, never contracted across two ops) in this process; only where they are
    # written differs.
    assert ours.dtype == dtype and torch.equal(ours, plain)
    inputs = (mx, my, *f, *c)
    for a, b in zip(
        torch.autograd.grad(ours, inputs, grad),
        torch.autograd.grad(plain, inputs, grad),
        strict=True,
    ):
        torch.testing.assert_close(a, b)
    columns = (mx, my, mx * my)
    ours = fastpath.interleave(columns, dtype)
    plain = torch.stack(columns, -1).to(dtype)
    assert torch.equal(ours, plain)
    grad = torch.randn(4, 5, 3, dtype=F64, generator=g).to(dtype)
    for a, b in zip(
        torch.autograd.grad(ours, (mx, my), grad, retain_graph=True),
        torch.autograd.grad(plain, (mx, my), grad),
        strict=True,
    ):
        torch.testing.assert_close(a, b)


def test_forward_mode_and_torch_func_take_the_plain_path():
    spec = SPECS[2]
    camera = spec.model(*spec.euroc, dtype=F64)
    points, pixels = points_and_pixels((6,))
    tangent = torch.randn_like(points)
    _, jvp = torch.func.jvp(lambda p: camera.project(p)[0], (points,), (tangent,))
    jacobian = torch.func.jacrev(lambda p: camera.project(p)[0])(points)
    torch.testing.assert_close(jvp, torch.einsum("nanb,nb->na", jacobian[:, :, :, :], tangent))
    rays = torch.func.vmap(lambda p: camera.unproject(p)[0])(pixels)
    torch.testing.assert_close(rays, camera.unproject(pixels)[0])


def test_broadcast_shape_matches_torch():
    for shapes in [((4, 1, 3), (5, 1), ()), ((2, 3), (3,)), ((1,), (7, 1, 1))]:
        assert fastpath.broadcast_shape(*shapes) == torch.broadcast_shapes(*shapes)
    with pytest.raises(RuntimeError):
        fastpath.broadcast_shape((2, 3), (4, 3))


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_switched_off_the_drivers_run_plain_torch_ops(spec, monkeypatch):
    # The public switch must reach every shortcut: no chunks, no column copies, no
    # hand-written autograd Function; and the results are the fast path's.
    camera = spec.model(*spec.euroc, dtype=F64)
    points, pixels = points_and_pixels((3000,))
    monkeypatch.setattr(fastpath, "CHUNK", 64)
    fast = camera.project(points), camera.unproject(pixels)
    calls = []
    for name in ("_pieces", "_interleave_into", "_affine_into"):
        monkeypatch.setattr(fastpath, name, lambda *args, name=name: calls.append(name))
    with fastpath.disabled():
        assert not fastpath.enabled()
        plain = camera.project(points), camera.unproject(pixels)
    assert fastpath.enabled()
    assert not calls, f"switched off, the drivers still took {sorted(set(calls))}"
    for (values, valid), (got, got_valid), (data, kind) in zip(
        fast, plain, ((points, "project"), (pixels, "unproject")), strict=True
    ):
        margin = broadcast_margin(kind, spec.name, camera.params, data)
        assert_masks_agree(got_valid, valid, margin, 64, F64, f"{spec.name} {kind} mask")
        # switched off, invalid points are rescaled as compiled code rescales them: their
        # values (meaningless) differ, so only the valid ones are compared
        both = (valid & got_valid)[..., None].expand_as(got)
        assert_within(got[both], values[both], rounding(values[both], 1, k=64, dtype=F64))


def test_the_switch_takes_only_a_bool():
    with pytest.raises(TypeError, match="on must be a bool"):
        fastpath.set_enabled(0)
    assert fastpath.enabled()
