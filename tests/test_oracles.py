"""Oracles that do not come from the library: closed forms written out here, from design.md.

- the warp of a fronto-parallel plane between two pinholes, ``u_src = u - f t_x / d`` and its
  general form, with the mask the geometry implies;
- the warp's mask through a fisheye target whose unprojection domain is a closed-form circle;
- fit reports (rms, max, coverage, points) recomputed from residuals computed here, with the
  UCM unprojection and the pinhole projection written out;
- unprojection masks at the boundaries of the parameter ranges (xi = +-1, alpha = 0, 0.5, 1,
  extreme beta) from the closed-form domains, including DS's s > 0 condition at xi = +-1;
- half precision: float16 and bfloat16 results are float64's rounded once (computed in float32);
- exact embeddings give the same pixels for every parameter value where they claim to exist;
- every output is finite next to the z = 0 plane, where 1 / z overflows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import example, given
from hypothesis import strategies as st

from models_spec import F64, SPEC_IDS, SPECS, boundary_extras
from unicam import DS, EUCM, MODELS, UCM, Pinhole
from unicam.convert import EMBEDDINGS, RIM, embed, fit
from unicam.warp import warp_grid

# ---------------------------------------------------------------------------------------------
# the warp of a fronto-parallel plane between two pinholes


def plane_warp(target, source, depth, t, target_size, source_size):
    """The source pixel of each target pixel for the plane z = depth (target frame) seen by two
    pinholes, the source displaced so that its points are the target's plus t:
    P = ((u - cx) / fx d, (v - cy) / fy d, d), u_src = fx' (P + t)_x / (P + t)_z + cx'."""
    fx, fy, cx, cy = target
    sfx, sfy, scx, scy = source
    width, height = target_size
    v, u = np.meshgrid(np.arange(height, dtype=float), np.arange(width, dtype=float), indexing="ij")
    x, y, z = (u - cx) / fx * depth + t[0], (v - cy) / fy * depth + t[1], depth + t[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        us, vs = sfx * x / z + scx, sfy * y / z + scy
    ranges = depth * np.sqrt(1 + ((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2)
    sw, sh = source_size
    inside = (us >= -0.5) & (us <= sw - 0.5) & (vs >= -0.5) & (vs <= sh - 0.5)
    # distance of each source pixel from the image edge, to leave rounding ties out
    edge = np.minimum.reduce([us + 0.5, sw - 0.5 - us, vs + 0.5, sh - 0.5 - vs])
    return us, vs, ranges, (z > 0) & inside, np.abs(edge)


@pytest.mark.parametrize("kind", ["z", "range"])
@given(
    f=st.floats(30.0, 120.0),
    shift=st.floats(-0.6, 0.6),
    lift=st.floats(-0.3, 0.3),
    forward=st.floats(-0.8, 0.8),
    depth=st.floats(0.5, 6.0),
)
@example(f=60.0, shift=0.25, lift=0.0, forward=0.0, depth=2.0)  # the plain lateral move
def test_pinhole_warp_of_a_plane_is_the_closed_form(kind, f, shift, lift, forward, depth):
    """A lateral move t_x gives u_src = u - f t_x / d (the example); any move gives the pinhole
    algebra above. The source has its own focal length, principal point and a smaller image,
    so a source size taken from the target would show in the mask."""
    target_size, source_size = (48, 32), (40, 30)
    target_params = (f, 0.9 * f, 23.1, 16.4)
    source_params = (1.1 * f, f, 19.6, 14.2)
    target = Pinhole(*target_params, size=target_size, dtype=F64)
    source = Pinhole(*source_params, size=source_size, dtype=F64)
    t = (-shift, lift, forward)  # T_src_tgt's translation: the source sits at -t
    us, vs, ranges, expected, edge = plane_warp(
        target_params, source_params, depth, t, target_size, source_size
    )
    T = torch.eye(4, dtype=F64)
    T[:3, 3] = torch.tensor(t, dtype=F64)
    d = torch.full((1, 1, 32, 48), depth, dtype=F64) if kind == "z" else torch.from_numpy(ranges)
    grid, valid = warp_grid(d.reshape(1, 1, 32, 48), T, target, source, kind=kind)
    clear = edge > 1e-6
    assert np.array_equal(valid[0, 0].numpy()[clear], expected[clear])
    normalised = np.stack(
        ((2 * us + 1) / source_size[0] - 1, (2 * vs + 1) / source_size[1] - 1), -1
    )
    torch.testing.assert_close(
        grid[0][torch.from_numpy(expected)], torch.from_numpy(normalised[expected])
    )
    assert (grid[0][~valid[0, 0]] < -1).all(), "invalid pixels point outside the image"


@pytest.mark.parametrize("shift", [0.1, -0.3])
def test_lateral_move_shifts_every_pixel_by_f_tx_over_d(shift):
    """The textbook case: one pinhole, moved sideways by t_x in front of a plane at z-depth d,
    sees the pixel u of the target at u_src = u - f t_x / d, v_src = v."""
    f, d = 60.0, 2.5
    camera = Pinhole(f, f, 23.5, 15.5, size=(48, 32), dtype=F64)
    T = torch.eye(4, dtype=F64)
    T[0, 3] = -shift  # target points in the source frame: the source sits at +t_x
    grid, valid = warp_grid(torch.full((1, 1, 32, 48), d, dtype=F64), T, camera, camera)
    v, u = np.meshgrid(np.arange(32.0), np.arange(48.0), indexing="ij")
    u_src = u - f * shift / d
    expected = (u_src >= -0.5) & (u_src <= 47.5)
    assert 0.5 < expected.mean() < 1
    assert np.array_equal(valid[0, 0].numpy(), expected)
    normalised = np.stack(((2 * u_src + 1) / 48 - 1, (2 * v + 1) / 32 - 1), -1)
    torch.testing.assert_close(grid[0][valid[0, 0]], torch.from_numpy(normalised[expected]))


def test_plane_warp_min_depth_is_a_strict_limit():
    camera = Pinhole(50.0, 50.0, 23.5, 15.5, size=(48, 32), dtype=F64)
    depth = torch.tensor([0.05, 0.1, 0.1 + 1e-9, 2.0], dtype=F64).repeat_interleave(12)
    depth = depth.reshape(1, 1, 1, 48).expand(1, 1, 32, 48)
    _, valid = warp_grid(depth, torch.eye(4, dtype=F64), camera, camera, min_depth=0.1)
    assert not valid[0, 0, :, :24].any() and valid[0, 0, :, 24:].all()


@pytest.mark.parametrize("kind", ["z", "range"])
@pytest.mark.parametrize("alpha", [0.8, 0.95])
def test_warp_mask_is_the_target_domain(kind, alpha):
    """A UCM target with a short focal length: its unprojection domain is the circle
    r^2 < 1 / (2 alpha - 1) (design.md), smaller than the image. With the identity pose every
    ray inside returns to its own pixel; nothing outside the circle may count as valid."""
    f, cx, cy = 14.0, 23.5, 15.5
    camera = UCM(f, f, cx, cy, alpha, size=(48, 32), dtype=F64)
    v, u = np.meshgrid(np.arange(32.0), np.arange(48.0), indexing="ij")
    r2 = ((u - cx) / f) ** 2 + ((v - cy) / f) ** 2
    limit = 1 / (2 * alpha - 1)
    if kind == "z":  # a z-depth needs a ray with positive z: mz > 0, r < 1 / alpha
        limit = min(limit, 1 / alpha**2)
    inside = r2 < limit
    assert 0.2 < inside.mean() < 0.9
    depth = torch.full((1, 1, 32, 48), 2.0, dtype=F64)
    grid, valid = warp_grid(depth, torch.eye(4), camera, camera, kind=kind)
    clear = np.abs(r2 - limit) > 1e-6
    assert np.array_equal(valid[0, 0].numpy()[clear], inside[clear])
    expected = np.stack(((2 * u + 1) / 48 - 1, (2 * v + 1) / 32 - 1), -1)
    torch.testing.assert_close(
        grid[0][valid[0, 0]], torch.from_numpy(expected[valid[0, 0].numpy()]), atol=1e-6, rtol=0
    )


# ---------------------------------------------------------------------------------------------
# fit reports, recomputed


def ucm_rays(u, v, fx, fy, cx, cy, alpha):
    """design.md's UCM unprojection and its domain, in numpy."""
    mx, my = (u - cx) / fx, (v - cy) / fy
    r2 = mx * mx + my * my
    root_arg = 1 - (2 * alpha - 1) * r2
    valid = root_arg > 0
    mz = (1 - alpha**2 * r2) / (alpha * np.sqrt(np.where(valid, root_arg, 1.0)) + 1 - alpha)
    rays = np.stack((mx, my, mz), -1)
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True), valid, r2


def grid_pixels(size, step):
    width, height = size
    v, u = np.meshgrid(
        np.arange(0, height, step, dtype=float),
        np.arange(0, width, step, dtype=float),
        indexing="ij",
    )
    return u.reshape(-1), v.reshape(-1)


def pinhole_pixels(rays, fx, fy, cx, cy):
    z = rays[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack((fx * rays[:, 0] / z + cx, fy * rays[:, 1] / z + cy), -1), z > 1e-9


@pytest.mark.parametrize("max_angle", [None, 40.0, 70.0])
def test_fit_report_of_a_fisheye_to_a_pinhole_recomputed(max_angle):
    """UCM alpha 0.75 sees 228 degrees; the image corners lie outside its circle. The fitted
    pixels are those the source sees with a margin of RIM pixels, within max_angle, whose rays
    the pinhole sees (z > 0, r < 1 / alpha); rms, max, points and coverage follow from the
    fitted pinhole's own projection, written out here."""
    size, step = (752, 480), 8
    params = (200.0, 210.0, 375.5, 239.5, 0.75)
    wide = UCM(*params, size=size, dtype=F64)
    pinhole, report = fit(wide, Pinhole, step=step, max_angle=max_angle)
    u, v = grid_pixels(size, step)
    rays, keep, r2 = ucm_rays(u, v, *params)
    for du, dv in ((RIM, 0), (-RIM, 0), (0, RIM), (0, -RIM)):
        keep &= ucm_rays(u + du, v + dv, *params)[1]
    if max_angle is not None:
        keep &= rays[:, 2] >= math.cos(math.radians(max_angle))
    seen = r2 < 1 / 0.75**2  # mz > 0
    assert np.abs(r2 - 1 / 0.75**2).min() > 1e-6  # no pixel on that edge
    fitted = keep & seen
    projected, front = pinhole_pixels(rays, *pinhole.params.tolist())
    error = np.linalg.norm(projected - np.stack((u, v), -1), axis=-1)
    assert report.points == fitted.sum()
    assert float(report.rms) == pytest.approx(math.sqrt(np.mean(error[fitted] ** 2)), rel=1e-9)
    assert float(report.max) == pytest.approx(error[fitted].max(), rel=1e-9)
    inside = (projected[:, 0] >= -0.5) & (projected[:, 0] <= 751.5)
    inside &= (projected[:, 1] >= -0.5) & (projected[:, 1] <= 479.5)
    coverage = (keep & front & inside).sum() / keep.sum()
    # (the report divides two integer counts in torch's default float32, then widens it)
    assert float(report.coverage) == pytest.approx(coverage, rel=1e-7)
    if max_angle is None:
        assert 0.5 < coverage < 1 and report.max > 2 * report.rms


def test_fit_report_of_ds_to_ucm_recomputed():
    """EuRoC's DS fitted by a UCM (design.md's reference calibrations): every pixel is fitted;
    the report's rms and max are those of the residuals computed here with the UCM projection
    u = fx x / (alpha |P| + (1 - alpha) z) + cx on the DS rays of design.md's formulas."""
    fx, fy, cx, cy, xi, alpha = (349.7560023050409, 348.72454229977037, 365.89440762590149,
                                 249.32995565708704, -0.2409573942178872, 0.566996899163044)  # fmt: skip
    ds = DS(fx, fy, cx, cy, xi, alpha, size=(752, 480), dtype=F64)
    ucm, report = fit(ds, UCM, step=8)
    u, v = grid_pixels((752, 480), 8)
    mx, my = (u - cx) / fx, (v - cy) / fy
    r2 = mx * mx + my * my
    mz = (1 - alpha**2 * r2) / (alpha * np.sqrt(1 - (2 * alpha - 1) * r2) + 1 - alpha)
    s = (mz * xi + np.sqrt(mz**2 + (1 - xi**2) * r2)) / (mz**2 + r2)
    x, y, z = s * mx, s * my, s * mz - xi
    gx, gy, gcx, gcy, a = ucm.params.tolist()
    denominator = a * np.sqrt(x * x + y * y + z * z) + (1 - a) * z
    error = np.hypot(gx * x / denominator + gcx - u, gy * y / denominator + gcy - v)
    assert report.points == len(u) and float(report.coverage) == 1.0
    assert float(report.rms) == pytest.approx(math.sqrt(np.mean(error**2)), rel=1e-9)
    assert float(report.max) == pytest.approx(error.max(), rel=1e-9)
    assert float(report.max) > 1.5 * float(report.rms)  # the corners: a real maximum


# ---------------------------------------------------------------------------------------------
# unprojection masks at the boundaries of the parameter ranges


def unified_domain(r2, alpha, beta=1.0):
    return np.full(r2.shape, True) if alpha <= 0.5 else r2 * (2 * alpha - 1) * beta < 1


def ds_domain(r2, xi, alpha):
    """DS: the unified circle, and s > 0 where the ray meets the unit sphere away from the
    projection centre. For |xi| < 1 that always holds; at xi = 1 the centre lies on the sphere
    and s = (mz + |mz|) / (...) is 0 wherever mz <= 0, i.e. r^2 >= 1 / alpha^2; at xi = -1,
    wherever mz >= 0, i.e. r^2 <= 1 / alpha^2 (everything for alpha = 0)."""
    valid = unified_domain(r2, alpha)
    with np.errstate(divide="ignore"):
        edge = 1 / alpha**2 if alpha > 0 else math.inf
    if xi == 1:
        valid &= r2 < edge
    elif xi == -1:
        valid &= r2 > edge
    return valid, edge


DS_EDGES = [(xi, alpha) for xi in (-1.0, 1.0) for alpha in (0.0, 0.3, 0.5, 0.57, 0.8, 1.0)]


@pytest.mark.parametrize(("xi", "alpha"), DS_EDGES)
def test_ds_unprojection_at_xi_plus_minus_one(xi, alpha):
    fx, fy, cx, cy = 100.0, 110.0, 320.0, 240.0
    camera = DS(fx, fy, cx, cy, xi, alpha, dtype=F64)
    r = np.concatenate(
        (np.linspace(0, 4, 401), [1 / alpha - 1e-6, 1 / alpha + 1e-6] if alpha else [])
    )
    phi = np.linspace(0.1, 6.0, len(r))
    mx, my = r * np.cos(phi), r * np.sin(phi)
    pixels = torch.from_numpy(np.stack((fx * mx + cx, fy * my + cy), -1))
    rays, valid = camera.unproject(pixels)
    expected, edge = ds_domain(r * r, xi, alpha)
    clear = np.abs(r * r - edge) > 1e-9
    if alpha > 0.5:
        clear &= np.abs(r * r - 1 / (2 * alpha - 1)) > 1e-9
    assert np.array_equal(valid.numpy()[clear], expected[clear])
    assert torch.isfinite(rays).all()
    # what is valid round-trips
    again, again_valid = camera.project(rays[valid])
    assert again_valid.all()
    torch.testing.assert_close(again, pixels[valid], atol=1e-6, rtol=0)


UNIFIED_EDGES = [
    (UCM, (alpha,)) for alpha in (0.0, 1e-12, 0.5 - 1e-12, 0.5, 0.5 + 1e-12, 0.75, 1 - 1e-12, 1.0)
] + [(EUCM, (alpha, beta)) for alpha in (0.0, 0.6, 1.0) for beta in (1e-6, 1e-2, 1.0, 10.0, 1e3)]


@pytest.mark.parametrize(("model", "extra"), UNIFIED_EDGES, ids=lambda x: str(x))
def test_unified_unprojection_mask_at_the_parameter_edges(model, extra):
    fx, fy, cx, cy = 300.0, 280.0, 320.0, 240.0
    camera = model(fx, fy, cx, cy, *extra, dtype=F64)
    alpha, beta = (extra[0], extra[1] if len(extra) > 1 else 1.0)
    bound = math.inf if alpha <= 0.5 else 1 / ((2 * alpha - 1) * beta)
    r = (
        np.geomspace(1e-3, 1e4, 300)
        if math.isinf(bound)
        else math.sqrt(bound) * np.linspace(0, 2, 301)
    )
    phi = np.linspace(-3.0, 3.0, len(r))
    pixels = torch.from_numpy(np.stack((fx * r * np.cos(phi) + cx, fy * r * np.sin(phi) + cy), -1))
    rays, valid = camera.unproject(pixels)
    expected = unified_domain(r * r, alpha, beta)
    clear = np.abs(r * r / bound - 1) > 1e-9 if math.isfinite(bound) else np.full(r.shape, True)
    assert np.array_equal(valid.numpy()[clear], expected[clear])
    assert torch.isfinite(rays).all()
    torch.testing.assert_close(rays.norm(dim=-1), torch.ones(len(r), dtype=F64))


# ---------------------------------------------------------------------------------------------
# half precision: computed in float32, rounded once


def half_ulp(values: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """Half the spacing of ``dtype`` at ``values``: the largest error of one rounding."""
    mantissa = {torch.float16: 10, torch.bfloat16: 7}[dtype]
    exponent = torch.floor(torch.log2(values.abs().clamp(min=2.0**-14)))
    return 2.0 ** (exponent - mantissa) / 2


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_half_inputs_are_computed_in_float32(spec, dtype):
    """design.md: float16 and bfloat16 are computed in float32 and returned in their dtype, so
    each pixel is the float64 pixel of the same (rounded) input, rounded once: within half an
    ulp of the half dtype, plus float32's own error. Half-precision arithmetic misses by ulps."""
    g = torch.Generator().manual_seed(11)
    points = torch.randn(4000, 3, dtype=F64, generator=g)
    points[:, 2] = points[:, 2].abs() + 0.7
    points = points.to(dtype)
    camera = spec.model(*spec.euroc, dtype=dtype)
    pixels, valid = camera.project(points)
    assert pixels.dtype == dtype
    exact, exact_valid = (
        spec.model(*spec.euroc, dtype=F64).to(dtype).to(F64).project(points.to(F64))
    )
    assert torch.equal(valid, exact_valid)
    ok = valid & (exact.abs() < 2000).all(-1)
    assert ok.float().mean() > 0.9
    error = (pixels.to(F64) - exact)[ok].abs()
    assert (error <= half_ulp(exact[ok], dtype) * (1 + 1e-6) + 2e-3).all(), error.max()
    rays, ray_valid = camera.unproject(pixels[ok])
    exact_rays, exact_ray_valid = camera.to(F64).unproject(pixels[ok].to(F64))
    assert ray_valid.all() and exact_ray_valid.all()
    ray_error = (rays.to(F64) - exact_rays).abs()
    assert (ray_error <= half_ulp(exact_rays, dtype) * (1 + 1e-6) + 1e-5).all(), ray_error.max()


# ---------------------------------------------------------------------------------------------
# embeddings and the z = 0 plane, over boundary-rich parameters


def embedding_pairs():
    return [pytest.param(s, t, id=f"{s}-to-{t}") for s, t in EMBEDDINGS]


@pytest.mark.parametrize(("source", "target"), embedding_pairs())
@given(data=st.data())
def test_an_embedding_that_exists_is_exact(source, target, data):
    """Whatever the parameters (drawn with their special values 0, 1, +-1 on purpose), an
    embedding either does not exist (None) or gives the same pixels and masks everywhere."""
    spec = next(s for s in SPECS if s.name == source)
    extra = data.draw(boundary_extras(spec), label="extra")
    camera = spec.camera((300.0, 310.0, 320.0, 240.0), extra)
    converted = embed(camera, target)
    if converted is None:
        return
    assert converted.name == target
    g = torch.Generator().manual_seed(5)
    points = torch.randn(500, 3, dtype=F64, generator=g)
    pixels, valid = camera.project(points)
    again, again_valid = converted.project(points)
    assert torch.equal(valid, again_valid)
    torch.testing.assert_close(again[valid], pixels[valid], rtol=0, atol=1e-9)


EDGE_PARAMETERS = {"ucm": [(0.0,), (1.0,)], "eucm": [(0.0, 1.0)], "ds": [(0.0, 0.0), (1.0, 1.0)]}


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64], ids=["f32", "f64"])
@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_outputs_are_finite_next_to_the_z_zero_plane(spec, dtype):
    """Points (1, 0.5, z) with z from 1 down to the smallest subnormal, either side of 0: 1 / z
    overflows long before z reaches 0, so a mask that is only z > 0 lets inf through."""
    tiny = torch.finfo(dtype).smallest_normal
    z = torch.cat((torch.logspace(0, math.log10(tiny) - 5, 200, dtype=F64), torch.zeros(1)))
    z = torch.cat((z, -z)).to(dtype)
    points = torch.stack((torch.ones_like(z), torch.full_like(z, 0.5), z), -1)
    for extra in [spec.euroc[4:], *EDGE_PARAMETERS.get(spec.name, [])]:
        camera = spec.model(300.0, 310.0, 320.0, 240.0, *extra, dtype=dtype)
        pixels, valid = camera.project(points)
        assert torch.isfinite(pixels).all(), (extra, z[~torch.isfinite(pixels).all(-1)][:3])
        assert valid[0], "a point 1 in front projects"


def test_every_registered_model_has_a_spec():
    # the panoramic destinations are tested by tests/test_panoramic.py (see test_registry.py)
    assert sorted(MODELS) == sorted([*SPEC_IDS, "cylindrical", "equirectangular"])


def test_warp_z_mask_is_the_ds_target_domain():
    """A DS target with xi < 0 behind a short focal length: outside its circle
    r^2 < 1 / (2 alpha - 1) some rays still have z > 0 (z = s mz - xi), so only the target's own
    mask keeps those pixels out of a z-depth warp."""
    f, cx, cy, xi, alpha = 14.0, 23.5, 15.5, -0.6, 0.8
    camera = DS(f, f, cx, cy, xi, alpha, size=(48, 32), dtype=F64)
    v, u = np.meshgrid(np.arange(32.0), np.arange(48.0), indexing="ij")
    mx, my = (u - cx) / f, (v - cy) / f
    r2 = mx * mx + my * my
    root_arg = 1 - (2 * alpha - 1) * r2
    inside = root_arg > 0
    mz = (1 - alpha**2 * r2) / (alpha * np.sqrt(np.where(inside, root_arg, 1.0)) + 1 - alpha)
    s = (mz * xi + np.sqrt(mz**2 + (1 - xi**2) * r2)) / (mz**2 + r2)
    z = s * mz - xi
    expected = inside & (z > 0)
    assert 0.2 < expected.mean() < 0.9
    depth = torch.full((1, 1, 32, 48), 2.0, dtype=F64)
    _, valid = warp_grid(depth, torch.eye(4), camera, camera, kind="z")
    clear = (np.abs(root_arg) > 1e-6) & (np.abs(z) > 1e-6)
    assert np.array_equal(valid[0, 0].numpy()[clear], expected[clear])


def test_mapping_error_does_not_depend_on_a_large_rotation():
    """mapping_error's R is compensated like any other rotation, however large. Two pinholes
    (focal lengths 0.1 % apart): turned by 100 degrees, a's rays leave b's field of view, so
    only an alignment that starts from the best rotation (Kabsch) fits every pixel; one that
    starts from the identity fits the few b still sees (0.19 px instead of 0.26 px)."""
    from unicam.convert import mapping_error
    from unicam.geometry import so3_exp

    a = Pinhole(400.0, 400.0, 375.5, 239.5, size=(752, 480), dtype=F64)
    b = Pinhole(400.4, 400.4, 375.5, 239.5, size=(752, 480), dtype=F64)
    plain = float(mapping_error(a, b, step=16))
    assert plain > 0.2
    for omega in ([1.75, 0.0, 0.0], [0.0, 0.0, 2.5]):
        R = so3_exp(torch.tensor(omega, dtype=F64))
        assert float(mapping_error(a, b, R=R, step=16)) == pytest.approx(plain, rel=1e-9)
