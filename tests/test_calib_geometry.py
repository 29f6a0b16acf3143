"""unicam.calib's geometry and bundle adjustment on problems with a known answer.

Two-view and absolute pose on rays (fisheye rays beyond 90 degrees included), triangulation,
the bundle adjustment's Schur-complement step against the dense normal equations (both of
its reductions), its gauge, its convergence to the true camera from a perturbed start on exact
observations, and the covariance against the scatter of fits to noisy observations.
"""

from __future__ import annotations

import math

import pytest
import torch

from unicam import DS, KB4, Pinhole
from unicam.calib.bundle import (
    Reconstruction,
    _Problem,
    adjust,
    intrinsics_basis,
    intrinsics_covariance,
)
from unicam.calib.geometry import (
    angle_between,
    epipolar_angle,
    essential_ransac,
    pnp_ransac,
    relative_pose,
    rotation_angle,
    skew,
    so3_exp,
    so3_log,
    tangent_basis,
    triangulate,
)
from unicam.convert import mapping_error

F64 = torch.float64


@pytest.fixture(autouse=True)
def one_thread():
    # many small operations: one thread runs them fastest (and a loaded machine slowest with two)
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


def random_rotation(g: torch.Generator, scale: float = 1.0) -> torch.Tensor:
    return so3_exp(torch.randn(3, generator=g, dtype=F64) * scale)


def unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True)


def scene(g: torch.Generator, count: int, spread: float = 4.0) -> torch.Tensor:
    """Points all around the origin (a fisheye sees them at any angle)."""
    direction = unit(torch.randn(count, 3, generator=g, dtype=F64))
    return direction * (2.0 + spread * torch.rand(count, 1, generator=g, dtype=F64))


def test_so3_log_inverts_exp_up_to_pi():
    g = torch.Generator().manual_seed(0)
    axis = unit(torch.randn(200, 3, generator=g, dtype=F64))
    angle = torch.rand(200, 1, generator=g, dtype=F64) * (math.pi - 1e-3)
    omega = axis * angle
    assert torch.allclose(so3_log(so3_exp(omega)), omega, atol=1e-7)
    assert torch.allclose(rotation_angle(so3_exp(omega)), angle[:, 0], atol=1e-9)


def test_tangent_basis_is_orthonormal_and_orthogonal():
    g = torch.Generator().manual_seed(1)
    b = unit(torch.randn(100, 3, generator=g, dtype=F64))
    E = tangent_basis(b)
    assert torch.allclose(E.transpose(-1, -2) @ E, torch.eye(2, dtype=F64).expand(100, 2, 2))
    assert (b[:, None, :] @ E).abs().max() < 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_essential_ransac_and_relative_pose_with_outliers_and_wide_rays(seed):
    g = torch.Generator().manual_seed(seed)
    X = scene(g, 300)
    R, t = random_rotation(g, 0.6), unit(torch.randn(3, generator=g, dtype=F64)) * 0.5
    X2 = X @ R.T + t
    b1, b2 = unit(X), unit(X2)
    assert angle_between(b1, torch.tensor([0.0, 0, 1], dtype=F64)).max() > math.radians(120)
    outliers = torch.rand(300, generator=g) < 0.25
    b2 = torch.where(outliers[:, None], unit(torch.randn(300, 3, generator=g, dtype=F64)), b2)
    noise = 1e-4
    b1 = unit(b1 + noise * torch.randn(300, 3, generator=g, dtype=F64))
    E, inliers = essential_ransac(b1, b2, 1e-3, generator=g)
    assert (inliers == ~outliers).float().mean() > 0.97
    R_, t_, front = relative_pose(E, b1[inliers], b2[inliers])
    assert math.degrees(float(rotation_angle(R_ @ R.T))) < 0.1
    assert math.degrees(float(angle_between(t_, unit(t)))) < 1.0
    assert front.float().mean() > 0.95
    assert epipolar_angle(E, b1[inliers], b2[inliers]).max() < 1e-3


def test_relative_pose_picks_the_one_decomposition_in_front_of_both_views():
    # of an essential matrix's four poses, the twisted pair puts a narrow field of points (a
    # pinhole's: 40 points 5 m ahead) all in front of one view and behind the other: only the
    # test on both views rejects it, whichever order the SVD lists them in, for E and -E
    g = torch.Generator().manual_seed(7)
    ahead = torch.tensor([0.0, 0.0, 5.0], dtype=F64)
    for _ in range(24):
        X = 0.2 * torch.randn(40, 3, generator=g, dtype=F64) + ahead
        R, t = random_rotation(g, 0.3), unit(torch.randn(3, generator=g, dtype=F64))
        X2 = X @ R.T + t
        b1, b2 = unit(X), unit(X2)
        for E in (skew(t) @ R, -(skew(t) @ R)):
            R_, t_, front = relative_pose(E, b1, b2)
            assert torch.allclose(R_, R, atol=1e-9) and torch.allclose(t_, t, atol=1e-9)
            assert front.all()


def test_triangulate_recovers_points_and_reports_parallax():
    g = torch.Generator().manual_seed(5)
    X = scene(g, 50)
    centres = torch.randn(50, 4, 3, generator=g, dtype=F64) * 0.3
    rays = unit(X[:, None] - centres)
    points, parallax = triangulate(rays, centres)
    assert torch.allclose(points, X, atol=1e-8)
    expected = angle_between(rays[:, :, None], rays[:, None, :]).amax((-1, -2))
    assert torch.all(parallax <= expected + 1e-12) and torch.all(parallax >= 0.5 * expected)
    # padding views (weight 0) change nothing
    weight = torch.ones(50, 4, dtype=F64)
    weight[:, 3] = 0
    padded_rays = rays.clone()
    padded_rays[:, 3] = unit(torch.randn(50, 3, generator=g, dtype=F64))
    points, _ = triangulate(padded_rays, centres, weight)
    assert torch.allclose(points, X, atol=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_pnp_ransac_on_rays_with_outliers(seed):
    g = torch.Generator().manual_seed(10 + seed)
    X = scene(g, 200) + torch.tensor([0.3, -0.2, 0.5], dtype=F64)
    R, t = random_rotation(g, 1.5), torch.randn(3, generator=g, dtype=F64)
    Xc = X @ R.T + t
    b = unit(Xc + 1e-3 * torch.randn(200, 3, generator=g, dtype=F64))
    outliers = torch.rand(200, generator=g) < 0.3
    b = torch.where(outliers[:, None], unit(torch.randn(200, 3, generator=g, dtype=F64)), b)
    R_, t_, inliers = pnp_ransac(b, X, 2e-3, generator=g)
    assert (inliers == ~outliers).float().mean() > 0.97
    assert math.degrees(float(rotation_angle(R_ @ R.T))) < 0.05
    assert float((t_ - t).norm()) < 0.01 * float(t.norm()) + 0.01


# ------------------------------------------------------------------------------------------------
# bundle adjustment


def make_problem(camera, frames: int, points: int, seed: int, noise: float = 0.0):
    """A ring of keyframes looking around the room, points seen wherever they project."""
    g = torch.Generator().manual_seed(seed)
    X = scene(g, points, 3.0)
    yaw = torch.linspace(0, 1.2, frames, dtype=F64)
    omega = torch.stack((0.2 * torch.sin(3 * yaw), yaw, 0.1 * torch.cos(2 * yaw)), -1)
    R = so3_exp(omega)
    R = R @ R[0].T
    centre = torch.stack((0.3 * torch.sin(2 * yaw), 0.1 * yaw, 0.3 * torch.cos(yaw) - 0.3), -1)
    t = -(R @ centre[..., None])[..., 0]
    Xc = (R[:, None] @ X[None, :, :, None])[..., 0] + t[:, None]
    pixels, valid = camera.project(Xc)
    valid &= camera.in_image(pixels)
    track, frame, pixel = [], [], []
    for i in range(points):
        seen = torch.nonzero(valid[:, i])[:, 0]
        if seen.numel() >= 2:
            track += [i] * seen.numel()
            frame += seen.tolist()
            pixel.append(pixels[seen, i])
    track, frame = torch.tensor(track), torch.tensor(frame)
    pixel = torch.cat(pixel) + noise * torch.randn(len(track), 2, generator=g, dtype=F64)
    used, track = torch.unique(track, return_inverse=True)
    X = X[used]
    anchor = torch.stack([frame[track == i].min() for i in range(used.numel())])
    X_a = (R[anchor] @ X[..., None])[..., 0] + t[anchor]
    rho = 1 / X_a.norm(dim=-1)
    recon = Reconstruction(
        type(camera), camera.size, camera.params.clone(), R, t, X_a * rho[:, None], rho,
        anchor, track, frame, pixel,
    )  # fmt: skip
    return recon


def perturbed(recon: Reconstruction, seed: int, scale: float = 1.0) -> Reconstruction:
    g = torch.Generator().manual_seed(seed)
    start = recon.clone()
    K = start.R.shape[0]
    factor = torch.ones_like(start.params)
    factor[:2] = 1.04
    start.params = start.params * factor
    start.params[2:4] += torch.tensor([3.0, -2.0], dtype=F64) * scale
    start.R[1:] = (
        so3_exp(0.01 * scale * torch.randn(K - 1, 3, generator=g, dtype=F64)) @ start.R[1:]
    )
    start.t[2:] += 0.01 * scale * torch.randn(K - 2, 3, generator=g, dtype=F64)
    start.inverse_depth *= 1 + 0.05 * scale * torch.randn(
        start.inverse_depth.shape, generator=g, dtype=F64
    )
    return start


@pytest.mark.parametrize("release", ["none", "focal", "all"])
def test_schur_step_equals_the_dense_solve(release):
    camera = DS(200.0, 201.0, 190.0, 130.0, xi=-0.2, alpha=0.57, size=(384, 256), dtype=F64)
    recon = perturbed(make_problem(camera, 6, 120, 0), 1)
    K, M = recon.R.shape[0], recon.bearing.shape[0]
    frames = torch.ones(K, dtype=torch.bool)
    frames[3] = False  # a held frame as well as the gauge
    problem = _Problem(
        recon, torch.arange(recon.track.shape[0]), frames, torch.ones(M, dtype=torch.bool),
        intrinsics_basis(DS, recon.params, release), (0, 1), "huber", 1.0,
    )  # fmt: skip
    system = problem.linearise(recon)
    for damping in (1e-5, 1e-1):
        reference = problem.dense_step(recon, damping)
        for dense in (True, False):
            step = problem.solve(system, damping, dense)
            for ours, theirs in zip(step, reference, strict=True):
                if theirs.numel():
                    scale = theirs.abs().max()
                    assert (ours - theirs).abs().max() <= 1e-9 * scale


@pytest.mark.parametrize(
    "camera",
    [
        DS(200.0, 201.0, 190.0, 130.0, xi=-0.2, alpha=0.57, size=(384, 256), dtype=F64),
        KB4(130.0, 130.0, 192.0, 128.0, 0.01, -0.02, 0.005, -0.001, size=(384, 256), dtype=F64),
        Pinhole(300.0, 302.0, 190.0, 130.0, size=(384, 256), dtype=F64),
    ],
    ids=["ds", "kb4", "pinhole"],
)
def test_adjust_recovers_the_camera_and_holds_the_gauge(camera):
    truth = make_problem(camera, 8, 200, 2)
    recon = perturbed(truth, 3)
    before = float(mapping_error(camera, recon.camera()))
    result = adjust(recon, release="all", iterations=60)
    assert result.final_cost < 1e-12 * max(result.initial_cost, 1)
    assert float(mapping_error(camera, recon.camera())) < 1e-6 < before
    # the gauge: the first pose and the distance between the first two centres are held
    assert torch.equal(recon.R[0], truth.R[0]) and torch.equal(recon.t[0], truth.t[0])
    centre = lambda r, k: -(r.R[k].T @ r.t[k])  # noqa: E731
    distance = lambda r: (centre(r, 1) - centre(r, 0)).norm()  # noqa: E731
    # (to first order in each step: the linearised gauge)
    assert torch.allclose(distance(recon), distance(perturbed(truth, 3)), rtol=1e-4)


def test_adjust_keeps_parameters_inside_their_bounds():
    # a UCM-like DS whose alpha wants to pass 1 from a start near it
    camera = DS(150.0, 150.0, 192.0, 128.0, xi=0.0, alpha=0.97, size=(384, 256), dtype=F64)
    recon = make_problem(camera, 6, 150, 4)
    recon.params[5] = 0.999
    recon.params[:2] *= 1.3  # far off: the steps push alpha up
    adjust(recon, release="all", iterations=30)
    assert 0.0 <= float(recon.params[5]) <= 1.0 and -1.0 <= float(recon.params[4]) <= 1.0


def test_covariance_matches_the_scatter_of_noisy_fits():
    camera = Pinhole(150.0, 151.0, 190.0, 130.0, size=(384, 256), dtype=F64)
    fits, predicted = [], []
    for seed in range(12):
        recon = make_problem(camera, 6, 400, 100 + seed, noise=0.5)
        adjust(recon, release="all", loss="l2", iterations=40)
        covariance, variance = intrinsics_covariance(recon, release="all", loss="l2")
        fits.append(recon.params)
        predicted.append(covariance.diagonal().sqrt())
        assert 0.15 < variance < 0.35  # 0.5 px noise per axis: 0.25 px^2
    scatter = torch.stack(fits).std(0)
    expected = torch.stack(predicted).mean(0)
    ratio = scatter / expected
    assert torch.all(ratio > 0.4) and torch.all(ratio < 2.0), ratio
