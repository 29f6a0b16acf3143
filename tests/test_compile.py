"""torch.compile(fullgraph=True) of whole camera uses: a camera built from its parameter tensor
(``from_params`` with its bounds check), by a constructor or by ``LearnableCamera``, then
projection and unprojection, against eager, for every model; the bounds check inside a
compiled graph; the reference trainer's loss.

Compiled and eager code round differently (fused, reordered operations; other vector widths),
so values are compared within a stated number of roundings of their terms and masks may differ
only within rounding of the domain boundary (tolerances.py, domains.py). These tests are marked
``isa``: dev.py test runs them again under ATEN_CPU_CAPABILITY=avx2 and =default.
"""

from __future__ import annotations

import math
import re

import pytest
import torch

from domains import (
    assert_gradient_of_copies,
    points_of_every_binade,
    project_margin,
    unproject_margin,
)
from models_spec import SPECS
from test_gradients import EDGE_POINTS, check_finite_and_masked
from tolerances import assert_masks_agree, assert_within, eps, pixel_tolerance, rounding
from trainer_module import load_trainer
from unicam import Cylindrical, Equirectangular, Pinhole
from unicam.learn import CameraSet, LearnableCamera

pytestmark = pytest.mark.isa

F32 = torch.float32

# every model of unicam/models/: the registry's (with their reference calibrations) and the
# panoramic destinations
MODELS = [(spec.model, spec.euroc, (752, 480)) for spec in SPECS] + [
    (Equirectangular, tuple(Equirectangular.full((512, 256)).params.tolist()), (512, 256)),
    (Cylindrical, (100.0, 100.0, 320.0, 240.0), (640, 480)),
]
IDS = [model.name for model, _, _ in MODELS]
B, N = 3, 96
# Roundings a compiled value may be off by, in units of its terms (an eager and a compiled
# projection each round a dozen operations; the worst case seen is 3).
K_VALUE = 32
K_MASK = 32


def backend(model) -> str:
    """Inductor's C++ code generation for the closed-form models; the polynomial models'
    unrolled Newton iterations (minutes of C++ compilation on 2 cores) are traced with
    aot_eager, which fails on a graph break just the same under fullgraph=True."""
    return (
        "aot_eager"
        if model.name
        in ("kb4", "radtan", "mei", "opencv", "thin_prism_fisheye", "rad_tan_thin_prism_fisheye")
        else "inductor"
    )


def parameters(reference, count=B):
    """``count`` distinct cameras around the reference calibration, float32 ``(count, P)``."""
    base = torch.tensor(reference, dtype=torch.float64)
    scale = torch.linspace(0.9, 1.1, count, dtype=torch.float64)[:, None]
    linear = base[:4] * scale
    return torch.cat((linear, base[4:].expand(count, -1)), -1).to(F32)


def inputs(size, seed=0):
    """Points all around the camera (some behind it) and pixels over the image and 100 px
    beyond, ``(B, N, 3)`` and ``(B, N, 2)`` float32."""
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(B, N, 3, generator=g)
    points[..., 2] += 0.8
    width, height = size
    extent = torch.tensor([width + 200.0, height + 200.0])
    pixels = torch.rand(B, N, 2, generator=g) * extent - 100
    return points, pixels


def assert_like_eager(model, params, points, pixels, got, expected):
    """Compiled ``(pixels, valid, rays, ray_valid)`` against eager, camera by camera."""
    (pix, valid, rays, ray_valid), (pix0, valid0, rays0, ray_valid0) = got, expected
    for i in range(len(params)):
        p = params[i].double()
        margin = project_margin(model.name, p.tolist(), points[i].double())
        assert_masks_agree(valid[i], valid0[i], margin, K_MASK, F32, f"{model.name} project mask")
        both = valid[i] & valid0[i]
        assert both.float().mean() > 0.3, "the test should see valid points"
        # near the boundary the denominators vanish: the pixel's rounding grows as 1 / margin
        condition = 1 / margin[both].clamp(min=1e-3)[:, None]
        tolerance = pixel_tolerance(pix0[i][both], p, K_VALUE, F32) * condition
        assert_within(pix[i][both], pix0[i][both], tolerance, f"{model.name} pixels")
        margin = unproject_margin(model.name, p.tolist(), pixels[i].double())
        assert_masks_agree(
            ray_valid[i], ray_valid0[i], margin, K_MASK, F32, f"{model.name} unproject mask"
        )
        both = ray_valid[i] & ray_valid0[i]
        assert both.float().mean() > 0.3, "the test should see valid pixels"
        # a unit ray's rounding: that of m = (u - c) / f, grown by 1 / sqrt(margin) near a
        # boundary where a square root's argument vanishes
        fx, fy, cx, cy = p[:4].tolist()
        u, v = pixels[i][both].double().unbind(-1)
        size = 1 + (u.abs() + abs(cx)) / fx + (v.abs() + abs(cy)) / fy
        condition = 1 / margin[both].clamp(min=1e-6).sqrt()
        tolerance = rounding(size * condition, k=K_VALUE, dtype=F32)[:, None]
        assert_within(rays[i][both], rays0[i][both], tolerance, f"{model.name} rays")


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_from_params_project_unproject_compile_and_match_eager(model, reference, size):
    """The issue's reproducer for every model: a camera built from its parameter tensor
    (bounds checked, the default) inside the compiled function, projection and unprojection,
    values and masks against eager."""
    torch._dynamo.reset()

    def use(params, points, pixels):
        camera = model.from_params(params)
        return (*camera.project(points), *camera.unproject(pixels))

    params = parameters(reference)
    points, pixels = inputs(size)
    compiled = torch.compile(use, fullgraph=True, backend=backend(model))
    got = compiled(params, points, pixels)
    assert_like_eager(model, params, points, pixels, got, use(params, points, pixels))


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_compiled_gradients_match_eager(model, reference, size):
    """The backward pass of the compiled function (the power-of-two rescaling's saturating
    gradient included), traced by AOT autograd on the aot_eager backend (inductor's C++ build
    of a backward graph takes minutes on 2 cores; its forward kernels are tested above),
    within a thousand roundings of each gradient's largest entry."""
    torch._dynamo.reset()

    def loss(params, points, pixels):
        camera = model.from_params(params)
        projected, valid = camera.project(points)
        rays, ray_valid = camera.unproject(pixels)
        return (projected * valid[..., None]).sum() + (rays * ray_valid[..., None]).sum()

    params = parameters(reference)
    points, pixels = inputs(size, seed=1)
    compiled = torch.compile(loss, fullgraph=True, backend="aot_eager")
    grads = []
    for function in (compiled, loss):
        leaves = [t.clone().requires_grad_(True) for t in (params, points, pixels)]
        function(*leaves).backward()
        grads.append([leaf.grad for leaf in leaves])
    for got, expected, what in zip(*grads, ("params", "points", "pixels"), strict=True):
        assert torch.isfinite(got).all()
        scale = expected.abs().amax()
        assert_within(got, expected, 1000 * eps(F32) * scale, f"{model.name} d/d{what}")


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_compiled_points_of_any_size_project_like_a_rescaled_copy(model, reference, size):
    """Compiled code rescales only the points outside the ordinary range, point by point
    (``scale_extreme_planes``); every other point passes through unscaled. In-front points of
    every binade of float32, from subnormal to the largest, in one tensor, interleaved and as
    planes: every one valid and projected to the pixel of its copy scaled into [0.5, 1) by the
    same compiled code, to the last bit (the copies take the unscaled path, the extreme points
    the scaled one, in the same kernel). The gradient, traced by AOT autograd, is the copy's
    times the scale."""
    torch._dynamo.reset()
    camera = model(*reference, size=size)
    points, copies, exponent = points_of_every_binade(model, reference, F32)
    both = torch.cat((points, copies))

    def project(points):
        return model.from_params(camera.params, check=False).project(points)

    def project_planes(x, y, z):
        return model.from_params(camera.params, check=False).project_planes(x, y, z)

    pixels, valid = torch.compile(project, fullgraph=True, backend=backend(model))(both)
    u, v, planar_valid = torch.compile(project_planes, fullgraph=True, backend=backend(model))(
        *both.T.contiguous()
    )
    assert valid.all() and planar_valid.all(), f"{int((~valid).sum())} points called invalid"
    # each layout against itself: the vectorised planar kernel rounds differently (FOV's atan)
    for projected in (pixels, torch.stack((u, v), -1)):
        got, expected = projected[: len(points)], projected[len(points) :]
        torch.testing.assert_close(got, expected, rtol=0, atol=0)

    compiled = torch.compile(lambda p: project(p)[0].sum(), fullgraph=True, backend="aot_eager")
    grads = []
    for inputs in (points, copies):
        leaf = inputs.clone().requires_grad_(True)
        compiled(leaf).backward()
        grads.append(leaf.grad)
    assert_gradient_of_copies(*grads, exponent, F32)


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_compiled_models_are_finite_with_denormals_flushed(
    model, reference, size, denormals_flushed
):
    """The compiled forms (the pinhole clamps its denominator at a floor that holds the
    smallest subnormal, which reads zero where denormals are flushed) on the origin, the axes
    and points either side of z = 0: finite pixels, and finite gradients that vanish on the
    invalid points, traced by AOT autograd; the pinhole's inductor kernel too."""
    torch._dynamo.reset()
    params = torch.tensor(reference, dtype=F32, requires_grad=True)
    points = EDGE_POINTS.to(F32).requires_grad_(True)

    def project(params, points):
        return model.from_params(params, check=False).project(points)

    pixels, valid = torch.compile(project, fullgraph=True, backend="aot_eager")(params, points)
    check_finite_and_masked(params, points, pixels, valid)
    assert not valid[0], "the origin has no projection"
    if model.name == "pinhole":
        pixels, _ = torch.compile(project, fullgraph=True)(params.detach(), points.detach())
        assert torch.isfinite(pixels).all(), pixels


@pytest.mark.parametrize("dtype", [torch.float64, F32], ids=["f64", "f32"])
def test_compiled_pinhole_passes_the_depth_gradient_exactly_where_valid(dtype):
    """The compiled pinhole divides by ``max(z, floor)`` with ``floor`` just above the
    boundary ``eps max(|x|, |y|)``; eager selects ``z`` by the mask. Either way the pixel's
    gradient to ``z`` (of the unmasked pixels) is zero exactly on the invalid points, on the
    boundary itself and a rounding either side of it at every scale, and the compiled
    gradients are eager's, traced by AOT autograd."""
    torch._dynamo.reset()
    eps = torch.finfo(dtype).eps
    rows = []
    for scale in (1.0, 3e-30, 2e30, 1e-38, 1e-300, 1e300):
        largest = torch.tensor(scale, dtype=dtype)
        if not 0 < largest < torch.finfo(dtype).max:
            continue
        boundary = largest * eps
        for z in (
            boundary,
            torch.nextafter(boundary, torch.tensor(math.inf, dtype=dtype)),
            torch.nextafter(boundary, torch.tensor(0.0, dtype=dtype)),
            2 * boundary,
            torch.ones((), dtype=dtype),
            torch.zeros((), dtype=dtype),
            -boundary,
        ):
            rows.append(torch.stack((largest, -largest / 2, z)))
    points = torch.stack(rows)
    params = torch.tensor([458.654, 457.296, 367.215, 248.375], dtype=dtype)

    def project(params, points):
        return Pinhole.from_params(params, check=False).project(points)

    compiled = torch.compile(project, fullgraph=True, backend="aot_eager")
    grads = []
    for function in (compiled, project):
        leaf = points.clone().requires_grad_(True)
        pixels, valid = function(params, leaf)
        pixels.sum().backward()
        assert torch.isfinite(pixels).all() and torch.isfinite(leaf.grad).all()
        assert torch.equal(valid, points[:, 2] > points[:, 0].abs() * eps)
        assert (leaf.grad[~valid, 2] == 0).all(), points[~valid & (leaf.grad[:, 2] != 0)]
        assert (leaf.grad[valid, 2] != 0).all()
        grads.append(leaf.grad)
    assert valid.any() and (~valid).any()
    torch.testing.assert_close(grads[0][valid], grads[1][valid], rtol=4 * eps, atol=0)


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_constructors_compile(model, reference, size):
    """Every constructor, from tensors and from Python numbers, inside a compiled function."""
    torch._dynamo.reset()
    params = parameters(reference)
    points, _ = inputs(size)

    def from_tensors(params, points):
        return model(*params.unbind(-1), size=size).project(points)

    numbers = [float(v) for v in reference]

    def from_numbers(points):
        return model(*numbers, size=size, dtype=torch.float32).project(points[0])

    # dynamo's own "eager" backend: what can fail here is tracing, not code generation
    compiled = torch.compile(from_tensors, fullgraph=True, backend="eager")
    for got, expected in zip(compiled(params, points), from_tensors(params, points), strict=True):
        assert got.shape == expected.shape and got.dtype == expected.dtype
    compiled = torch.compile(from_numbers, fullgraph=True, backend="eager")
    got, valid = compiled(points)
    expected, valid0 = from_numbers(points)
    margin = project_margin(model.name, numbers, points[0].double())
    assert_masks_agree(valid, valid0, margin, K_MASK, F32)
    both = valid & valid0
    tolerance = pixel_tolerance(expected[both], torch.tensor(numbers), K_VALUE, F32)
    assert_within(got[both], expected[both], tolerance / margin[both].clamp(min=1e-3)[:, None])


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_learnable_cameras_compile(model, reference, size):
    """LearnableCamera's camera and CameraSet's flipped batch in a compiled training step."""
    torch._dynamo.reset()
    learnable = LearnableCamera(model, size, reference)
    cameras = CameraSet({"a": learnable, "b": LearnableCamera.from_size(model, size)})
    points, pixels = inputs(size)
    flip = torch.tensor([False, True, False])

    def step(points, pixels):
        batch = cameras.batch(["a", "b", "a"], flip=flip)
        single, _ = learnable().project(points[0])
        return single, batch.params, *batch.project(points), *batch.unproject(pixels)

    compiled = torch.compile(step, fullgraph=True, backend="eager")  # tracing is the test
    single, params, *got = compiled(points, pixels)
    ((single * 0).sum() + got[0].nan_to_num().sum() + got[2].sum()).backward()
    assert learnable.raw.grad is not None and torch.isfinite(learnable.raw.grad).all()
    single0, params0, *expected = step(points, pixels)
    assert_within(params, params0, rounding(params0, k=4, dtype=F32), "learned parameters")
    assert_like_eager(model, params0.detach(), points, pixels, got, expected)


class GraphRecorder:
    """A backend that keeps the FX graphs dynamo hands it and runs them as they are."""

    def __init__(self):
        self.graphs = []

    def __call__(self, graph, example_inputs):
        self.graphs.append(graph)
        return graph.forward


@pytest.mark.parametrize(("model", "reference", "size"), MODELS, ids=IDS)
def test_bounds_are_checked_inside_the_compiled_graph(model, reference, size):
    """What a compiled caller gets for out-of-bounds parameters: no graph break (one graph,
    fullgraph), the check as torch._assert_async nodes in it (no data-dependent branch, so no
    host sync on a GPU), and on the CPU a RuntimeError naming the parameter and its bound
    when the graph runs. Eager raises ValueError with the value."""
    torch._dynamo.reset()
    recorder = GraphRecorder()

    def use(params, points):
        return model.from_params(params).project(points)

    compiled = torch.compile(use, fullgraph=True, backend=recorder)
    params = parameters(reference)
    points, _ = inputs(size)
    compiled(params, points)
    assert len(recorder.graphs) == 1
    asserts = [
        node
        for node in recorder.graphs[0].graph.nodes
        if node.op == "call_function" and node.target is torch._assert_async
    ]
    assert len(asserts) == len(model.param_names), "one assertion per parameter"
    for index, name in enumerate(model.param_names):
        bad = params.clone()
        bad[1, index] = -1e6 if name in ("fx", "fy") else float("nan")
        bound = re.escape(model._describe(model.bound(name)))
        with pytest.raises(
            RuntimeError, match=f"^{model.__name__} parameter {name} must be {bound}$"
        ):
            compiled(bad, points)
        with pytest.raises(ValueError, match=f"parameter {name} must be {bound}, got .* at batch"):
            use(bad, points)
    assert len(recorder.graphs) == 1, "the failing calls reused the graph"
    if model.name == "ucm":  # and the same from inductor's generated C++ (once: it is slow)
        torch._dynamo.reset()
        bad = params.clone()
        bad[0, 4] = 1.5
        with pytest.raises(RuntimeError, match="^UCM parameter alpha must be in \\[0, 1\\]$"):
            torch.compile(use, fullgraph=True)(bad, points)


def test_the_trainers_loss_compiles():
    """The reference trainer's compute_loss on a tiny batch (2 samples of 3 frames, 64 x 48)
    with a flipped LearnableCamera batch, compiled whole with fullgraph=True on the aot_eager
    backend (dynamo and AOT autograd trace the camera batch, the warps of both context frames,
    kornia's SSIM and the per-pixel minimum as one forward and one backward graph), loss and
    intrinsics gradients against eager; and its unicam part, the camera batch and the view
    synthesis, with inductor. The depth and the poses are given (the trainer's --oracle
    path): tracing the two networks as well takes minutes on 2 cores and tests torch, not
    unicam."""
    pytest.importorskip("kornia")
    trainer = load_trainer()
    from unicam import UCM
    from unicam.warp import synthesize

    torch.manual_seed(0)
    size = (64, 48)
    cameras = CameraSet({"s": LearnableCamera.from_size(UCM, size)})
    frames = torch.rand(2, 3, 3, size[1], size[0])
    flip = torch.tensor([False, True])
    depth = 1 + 4 * torch.rand(2, 1, size[1], size[0])
    T = torch.eye(4).repeat(2, 1, 1)
    T[:, 0, 3] = 0.05
    poses = [T, torch.linalg.inv(T)]

    def loss(frames, depth):
        batch = cameras.batch(["s", "s"], flip=flip)
        return trainer.compute_loss(None, None, batch, frames, frames, depth=depth, poses=poses)

    torch._dynamo.reset()
    compiled = torch.compile(loss, fullgraph=True, backend="aot_eager")
    values, grads = [], []
    for function in (compiled, loss):
        cameras.zero_grad()
        torch.manual_seed(1)  # compute_loss adds noise to the identity loss
        value = function(frames, depth)
        value.backward()
        values.append(value.detach())
        grads.append(cameras["s"].raw.grad.clone())
    assert torch.isfinite(values[0]) and torch.isfinite(grads[0]).all()
    assert grads[1].abs().max() > 0, "the loss depends on the intrinsics"
    # the same kernels on both sides (aot_eager generates no code): within rounding
    torch.testing.assert_close(values[0], values[1], rtol=1e-5, atol=0)
    torch.testing.assert_close(grads[0], grads[1], rtol=1e-3, atol=1e-3 * grads[1].abs().max())

    def warp(frames, depth):
        batch = cameras.batch(["s", "s"], flip=flip)
        return synthesize(frames[:, 0], depth, T, batch, batch, kind="range")

    torch._dynamo.reset()
    with torch.no_grad():
        warped, valid = torch.compile(warp, fullgraph=True)(frames, depth)
        warped0, valid0 = warp(frames, depth)
    assert (valid == valid0).float().mean() > 0.99 and valid0.float().mean() > 0.5
    both = (valid & valid0).expand_as(warped)
    # bilinear samples of values in [0, 1] at positions within float32 rounding of each other
    # (a few 1e-6 px for coordinates below 64) differ by a few 1e-6: 1e-4 is 30 times that
    torch.testing.assert_close(warped[both], warped0[both], rtol=0, atol=1e-4)
