"""Round trips inside the valid domain and masks that agree with the analytic domain boundary."""

import math

import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from models_spec import F64, SPEC_IDS, SPECS, directions, linear_params

seeds = st.integers(0, 2**31 - 1)


def random_directions(half_angle, count, seed, margin=1e-3):
    """Directions spread over the whole domain, kept ``margin`` radians inside its boundary."""
    g = torch.Generator().manual_seed(seed)
    top = max(half_angle - margin, 0.0)
    # uniform in cos(theta) over the cap, plus the axis and the edge of the cap exactly
    cos = torch.empty(count, dtype=F64).uniform_(math.cos(top), 1.0, generator=g)
    theta = torch.cat((torch.acos(cos), torch.tensor([0.0, top], dtype=F64)))
    phi = torch.empty(theta.shape, dtype=F64).uniform_(-math.pi, math.pi, generator=g)
    return directions(theta, phi)


def conditioning(spec, extra) -> float:
    """How many digits the model's formulas lose at these parameters, as a relative error.

    DS next to xi = -1 (with xi > -1) subtracts nearly equal numbers: its unprojection's
    mz xi + sqrt(mz^2 + (1 - xi^2) r^2) and its projection's xi |P| + z near the axis, which
    costs a relative eps / (1 + xi) (measured 8e-8 at 1 + xi = 1e-9). Elsewhere nothing."""
    if spec.name == "ds" and -1 < extra[0] < -0.999:
        return 4 * 2.0**-52 / (1 + extra[0])
    return 0.0


def ds_round_trip_cancellation(linear, extra, pixels):
    """How many times over DS's pixel -> ray -> pixel round trip loses a rounding, per pixel:
    the cancellation ratios ``(|a| + |b|) / |a + b|`` of its two subtractions of nearly equal
    numbers, the unprojection's ``s = mz xi + sqrt(mz^2 + (1 - xi^2) r^2)`` and the
    projection's ``k = xi d1 + z`` (both large next to xi = -1), computed in closed form from
    design.md's formulas in float64. Measured: the round trip's error stays below 2.5 eps times
    the pixel's size times this sum (xi from -0.9 to -1 + 1e-10 and 0.3 to 1 - 1e-6, alpha 0
    to 1, 60 pixel sets each); the test allows 8."""
    (fx, fy, cx, cy), (xi, alpha) = linear, extra
    mx, my = (pixels[:, 0] - cx) / fx, (pixels[:, 1] - cy) / fy
    r2 = mx * mx + my * my
    root_arg = (1 - (2 * alpha - 1) * r2).clamp(min=0)
    mz = (1 - alpha**2 * r2) / (alpha * torch.sqrt(root_arg) + 1 - alpha)
    root = torch.sqrt(mz * mz + (1 - xi * xi) * r2)
    unproject = ((mz * xi).abs() + root) / (mz * xi + root).abs()
    s = (mz * xi + root) / (mz * mz + r2)
    z = s * mz - xi
    d1 = torch.sqrt(s * s * r2 + z * z)
    project = ((xi * d1).abs() + z.abs()) / (xi * d1 + z).abs()
    return unproject + project


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(data=st.data(), linear=linear_params, seed=seeds)
def test_unproject_of_project_is_the_unit_ray(spec, data, linear, seed):
    extra = data.draw(spec.extra(), label="extra")
    camera = spec.camera(linear, extra)
    limit = spec.half_angle(*extra)
    # 1e-3 rad inside the boundary, or a thousandth of the domain where it is smaller (DS next
    # to xi = -1 sees a cone of a few microradians; at xi = -1, alpha = 0 nothing at all).
    rays = random_directions(limit, 256, seed, margin=min(1e-3, 1e-3 * limit))
    distance = torch.logspace(-2, 2, rays.shape[0], dtype=F64)[:, None]
    pixels, valid = camera.project(rays * distance)
    if limit < 1e-3:
        # DS at or within about 1e-6 of xi = -1 with alpha near 0 or 1: a cone of less than
        # 0.06 degrees around the axis (none at all at xi = -1, alpha = 0), where
        # z = cos(theta) rounds towards 1 and k = xi |P| + z towards 0, so no digits are left to
        # round-trip a point next to its edge. The mask tests cover that edge.
        if extra[0] == -1:
            assert not valid[(rays[:, 0] == 0) & (rays[:, 1] == 0)].any()
        return
    if spec.name == "ds" and extra[0] == -1:
        # The optical axis meets the second sphere's centre (k = 0): the one direction with no
        # projection; every direction next to it has one.
        axis = (rays[:, 0] == 0) & (rays[:, 1] == 0)
        assert axis.any() and not valid[axis].any()
        rays, pixels, valid = rays[~axis], pixels[~axis], valid[~axis]
    assert valid.all(), f"points inside the domain marked invalid: {rays[~valid][:3]}"
    back, back_valid = camera.unproject(pixels)
    assert back_valid.all()
    torch.testing.assert_close(back, rays, atol=1e-9 + conditioning(spec, extra), rtol=0)
    torch.testing.assert_close(back.norm(dim=-1), torch.ones(len(rays), dtype=F64))


def random_pixels(camera, r2_max, count, seed, margin=1e-3, r_cap=20.0):
    """Pixels whose normalised radius lies inside the unprojection domain (capped at r_cap)."""
    g = torch.Generator().manual_seed(seed)
    r_top = min(math.sqrt(r2_max * (1 - margin)) if math.isfinite(r2_max) else r_cap, r_cap)
    r = r_top * torch.sqrt(torch.rand(count, dtype=F64, generator=g))
    r = torch.cat((r, torch.tensor([0.0, r_top], dtype=F64)))
    phi = torch.empty(r.shape, dtype=F64).uniform_(-math.pi, math.pi, generator=g)
    fx, fy, cx, cy = camera.params[:4].tolist()
    return torch.stack((fx * r * torch.cos(phi) + cx, fy * r * torch.sin(phi) + cy), -1)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(data=st.data(), linear=linear_params, seed=seeds)
def test_project_of_unproject_is_the_pixel(spec, data, linear, seed):
    extra = data.draw(spec.extra(), label="extra")
    camera = spec.camera(linear, extra)
    pixels = random_pixels(camera, spec.r2_max(*extra), 256, seed)
    rays, valid = camera.unproject(pixels)
    if spec.name == "ds" and abs(extra[0]) == 1:
        # xi = +-1 puts the projection centre on the sphere: a pixel whose ray meets it only at
        # that centre (s = 0) sees nothing. With mz = 1 - alpha^2 r^2 over a positive
        # denominator, s = 0 where mz <= 0 for xi = 1 and where mz >= 0 for xi = -1.
        fx, fy, cx, cy = linear
        r2 = ((pixels[:, 0] - cx) / fx) ** 2 + ((pixels[:, 1] - cy) / fy) ** 2
        mz = 1 - extra[1] ** 2 * r2
        expected = mz > 0 if extra[0] == 1 else mz < 0
        clear = mz.abs() > 1e-9
        assert torch.equal(valid[clear], expected[clear])
    else:
        assert valid.all(), f"pixels inside the domain marked invalid: {pixels[~valid][:3]}"
    again, again_valid = camera.project(rays[valid])
    assert again_valid.all()
    if spec.name == "ds":
        # per pixel: 8 eps times the pixel's size times the cancellations of this round trip
        scale = (
            8
            * 2.0**-52
            * pixels[valid].abs().amax(-1)
            * ds_round_trip_cancellation(linear, extra, pixels[valid])
        )
        error = (again - pixels[valid]).abs().amax(-1)
        bad = error > 1e-7 + scale
        assert not bad.any(), (pixels[valid][bad][:3], error[bad][:3], scale[bad][:3])
    else:
        torch.testing.assert_close(again, pixels[valid], atol=1e-7, rtol=0)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(data=st.data(), linear=linear_params)
def test_projection_mask_is_the_exact_domain(spec, data, linear):
    """Just inside the analytic boundary: valid and round-trips. Just outside: invalid."""
    extra = data.draw(spec.extra(), label="extra")
    camera = spec.camera(linear, extra)
    limit = spec.half_angle(*extra)
    phi = torch.linspace(-math.pi, math.pi, 9, dtype=F64)
    # A relative margin, but at least 1e-6 rad: DS next to xi = -1 has domains of a few
    # microradians (none at all for alpha = 0), where a relative margin is below rounding.
    margin = 1e-6 * max(limit, 1.0)
    if limit > margin:
        inside = directions(torch.full_like(phi, limit - margin), phi)
        pixels, valid = camera.project(inside)
        assert valid.all()
        rays, ray_valid = camera.unproject(pixels)
        assert ray_valid.all()
        torch.testing.assert_close(rays, inside, atol=1e-5, rtol=0)
    if limit < math.pi - margin:
        outside = directions(torch.full_like(phi, limit + margin), phi)
        _, valid = camera.project(outside)
        assert not valid.any()


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(data=st.data(), linear=linear_params)
def test_unprojection_mask_is_the_exact_domain(spec, data, linear):
    extra = data.draw(spec.extra(), label="extra")
    phi = torch.linspace(-math.pi, math.pi, 9, dtype=F64)
    # the domain's squared radius along each azimuth (a circle for all but RadTan)
    r2_max = torch.from_numpy(spec.r2_boundary(extra, phi.numpy()))
    if spec.name == "ds":
        extra = (max(-0.999, min(0.999, extra[0])), extra[1])  # xi = +-1 covered above
    camera = spec.camera(linear, extra)
    fx, fy, cx, cy = linear

    def ring(r2):
        r = torch.sqrt(torch.as_tensor(r2, dtype=F64))
        return torch.stack((fx * r * torch.cos(phi) + cx, fy * r * torch.sin(phi) + cy), -1)

    if torch.isinf(r2_max).all():
        _, valid = camera.unproject(ring(1e6))
        assert valid.all()
        return
    rays, valid = camera.unproject(ring(r2_max * (1 - 1e-6)))
    assert valid.all()
    pixels, pixel_valid = camera.project(rays)
    assert pixel_valid.all()
    # Relative too: with alpha just above 0.5 the circle is 2e6 px wide and its edge looks
    # nearly straight back, where alpha d + (1 - alpha) z cancels (measured 2e-8 relative).
    # Mei's distortion raises that point's radius to the fifth power, and its relative error
    # with it (measured 2.2e-7 at xi = 1 + 1e-9, k2 = 0.125).
    rtol = 5e-7 if spec.name == "mei" else 1e-7
    torch.testing.assert_close(pixels, ring(r2_max * (1 - 1e-6)), atol=1e-5, rtol=rtol)
    _, valid = camera.unproject(ring(r2_max * (1 + 1e-6)))
    assert not valid.any()


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
@given(data=st.data(), linear=linear_params, seed=seeds)
def test_valid_means_round_trip_on_arbitrary_points(spec, data, linear, seed):
    """Over points anywhere (no knowledge of the domain): what the mask accepts round-trips."""
    extra = data.draw(spec.extra(), label="extra")
    camera = spec.camera(linear, extra)
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(512, 3, dtype=F64, generator=g)
    pixels, valid = camera.project(points)
    rays, ray_valid = camera.unproject(pixels[valid])
    unit = points[valid] / points[valid].norm(dim=-1, keepdim=True)
    # Only the last ~1e-6 rad before a fisheye boundary is ill-conditioned in float64.
    theta = torch.acos(unit[:, 2].clamp(-1, 1))
    clear = theta < spec.half_angle(*extra) - 1e-4
    assert ray_valid[clear].all()
    torch.testing.assert_close(rays[clear], unit[clear], atol=1e-8, rtol=0)


def test_ds_domain_is_wider_than_basalt():
    """design.md: for xi = 0.9, alpha = 0.7 the exact limit is 169.8 deg, Basalt's 145.8 deg."""
    from unicam import DS

    assert math.degrees(SPECS[3].half_angle(0.9, 0.7)) == pytest.approx(169.8, abs=0.05)
    camera = DS(300.0, 300.0, 320.0, 240.0, xi=0.9, alpha=0.7, dtype=F64)
    theta = torch.deg2rad(torch.tensor([140.0, 150.0, 160.0, 169.7, 169.9], dtype=F64))
    points = directions(theta, torch.zeros_like(theta))
    _, valid = camera.project(points)
    assert valid.tolist() == [True, True, True, True, False]
    w1 = 0.3 / 0.7
    w2 = (w1 + 0.9) / math.sqrt(2 * w1 * 0.9 + 0.9**2 + 1)
    assert math.degrees(math.acos(-w2)) == pytest.approx(145.8, abs=0.05)


def test_ucm_mask_is_tighter_than_basalt():
    """Basalt tests the (1 - alpha)-scaled radius; pixels between the two tests must be invalid."""
    from unicam import UCM

    alpha = 0.8
    camera = UCM(300.0, 300.0, 0.0, 0.0, alpha, dtype=F64)
    r_exact = math.sqrt(1 / (2 * alpha - 1))
    r_basalt = r_exact / (1 - alpha)
    r = torch.tensor([0.99 * r_exact, 1.01 * r_exact, 0.5 * (r_exact + r_basalt)], dtype=F64)
    rays, valid = camera.unproject(torch.stack((300.0 * r, torch.zeros_like(r)), -1))
    assert valid.tolist() == [True, False, False]
    assert torch.isfinite(rays).all()


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_float32_round_trip_on_the_reference_calibration(spec):
    width, height = 752, 480
    camera = spec.model(*spec.euroc, dtype=torch.float32, size=(width, height))
    u, v = torch.meshgrid(torch.arange(0, width, 7.0), torch.arange(0, height, 7.0), indexing="xy")
    pixels = torch.stack((u, v), -1)
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    again, again_valid = camera.project(rays)
    assert again_valid.all()
    torch.testing.assert_close(again, pixels, atol=2e-3, rtol=0)
