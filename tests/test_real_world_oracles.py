"""Outside oracles of the models that SLAM, SfM and NeRF calibrations bring (issue 17).

- Mei: OpenCV's ``cv2.omnidir.projectPoints`` with ``D = [k1, k2, p1, p2]`` (opencv-contrib);
  its ``undistortPoints`` where its answer is a solution inside the domain.
- OpenCV's full model: ``cv2.projectPoints`` with the 12-coefficient distortion vector, and
  COLMAP's FULL_OPENCV and OPENCV cameras (pycolmap 4.2.1's own pixels and rays, in
  tests/data/colmap/).
- FOV: COLMAP's FOV camera, and the closed form where COLMAP's small-w branch is not exact.
- COLMAP's THIN_PRISM_FISHEYE camera.
- COLMAP's RAD_TAN_THIN_PRISM_FISHEYE (Project Aria's FisheyeRadTanThinPrism): COLMAP's own
  camera (pycolmap), and two transcriptions of the formula, COLMAP's models.h and
  projectaria_tools' FisheyeRadTanThinPrism.h, on random cameras and on Aria's calibrations.

Each comparison runs over hypothesis-drawn parameters (the Spec's strategies) and points all
around the camera; the oracle is compared where unicam's mask says the model is defined
(OpenCV evaluates its formula everywhere, also where two points share a pixel).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from models_spec import (
    ARIA_RGB,
    ARIA_SLAM_LEFT,
    F64,
    SPECS,
    linear_params,
    mei_half_angle,
    opencv_half_angle,
    rttp_half_angle,
)
from unicam import FOV, Mei, OpenCV, Pinhole, RadTan, RadTanThinPrismFisheye, ThinPrismFisheye

cv2 = pytest.importorskip("cv2")

MEI_SPEC = next(spec for spec in SPECS if spec.model is Mei)
seeds = st.integers(0, 2**31 - 1)


def matrix(linear):
    fx, fy, cx, cy = linear
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def points_around(seed, count=400):
    """Points in every direction (behind the camera too), near and far."""
    g = torch.Generator().manual_seed(seed)
    points = torch.randn(count, 3, dtype=F64, generator=g)
    return points * torch.logspace(-2, 2, count, dtype=F64)[:, None]


def pixel_scale(pixels):
    return pixels.abs().clamp(min=1.0)


# ------------------------------------------------------------------------------------------------
# Mei against cv2.omnidir


def omnidir_project(linear, extra, points):
    xi, *d = extra
    pixels, _ = cv2.omnidir.projectPoints(
        np.ascontiguousarray(points.numpy().reshape(1, -1, 3)),
        np.zeros(3),
        np.zeros(3),
        matrix(linear),
        float(xi),
        np.array([d], dtype=np.float64),
    )
    return torch.from_numpy(pixels.reshape(-1, 2))


@settings(max_examples=40, deadline=None)
@given(data=st.data(), linear=linear_params, seed=seeds)
def test_mei_projects_as_opencv_omnidir(data, linear, seed):
    extra = data.draw(MEI_SPEC.extra(), label="extra")
    camera = Mei(*linear, *extra, dtype=F64)
    points = points_around(seed)
    pixels, valid = camera.project(points)
    expected = omnidir_project(linear, extra, points)
    # relative to the pixel's size: the quintic term makes pixels 1e9 px out near the edges
    error = ((pixels - expected).abs() / pixel_scale(expected))[valid]
    assert error.numel() == 0 or float(error.max()) < 1e-12
    # and the mask is the domain: points well inside the cone are valid
    theta = torch.acos((points[:, 2] / points.norm(dim=-1)).clamp(-1, 1))
    assert valid[theta < 0.99 * mei_half_angle(*extra)].all()


def test_mei_real_calibrations_agree_with_omnidir_to_1e_12_px():
    """VINS-Fusion's EuRoC cam0_mei.yaml (xi 3.6) and the T265 omni-radtan camchain (xi 2.0):
    every pixel of the image unprojected and projected back by OpenCV; and OpenCV's
    undistortion (cv2.omnidir.undistortPoints, which returns the unit-sphere point's x/z, y/z)
    against unicam's rays."""
    cameras = [
        (MEI_SPEC.euroc, (752, 480)),
        (
            (840.3541786270555, 841.7395501100224, 426.05865129442844, 400.00487827975144,
             2.001096742981025, 0.26251514138713067, -0.8542295909903589,
             0.005012383463787277, 0.0003963320511238702),
            (848, 800),
        ),
    ]  # fmt: skip
    for params, (width, height) in cameras:
        camera = Mei(*params, dtype=F64)
        u, v = torch.meshgrid(
            torch.arange(0, width, 8.0, dtype=F64),
            torch.arange(0, height, 8.0, dtype=F64),
            indexing="xy",
        )
        pixels = torch.stack((u, v), -1).reshape(-1, 2)
        rays, valid = camera.unproject(pixels)
        # EuRoC's whole image; the T265's corners lie outside its fisheye circle
        assert valid.all() if width == 752 else 0.8 < valid.double().mean() < 1
        pixels, rays = pixels[valid], rays[valid]
        again = omnidir_project(params[:4], params[4:], rays)
        assert float((again - pixels).abs().max()) < 1e-9
        mine, _ = camera.project(rays)
        assert float((mine - again).abs().max()) < 1e-12 * max(width, height)
        undistorted = cv2.omnidir.undistortPoints(
            np.ascontiguousarray(pixels.numpy().reshape(1, -1, 2)),
            matrix(params[:4]),
            np.array([params[5:]]),
            np.array([params[4]]),
            np.eye(3),
        ).reshape(-1, 2)
        # OpenCV's undistortion is a 20-step fixed-point iteration: where it converged its
        # answer is unicam's ray to the iteration's accuracy
        ours = (rays[:, :2] / rays[:, 2:]).numpy()
        converged = np.abs(omnidir_project(params[:4], params[4:], torch.from_numpy(
            np.concatenate((undistorted, np.ones((len(undistorted), 1))), 1)
        )).numpy() - pixels.numpy()).max(1) < 1e-6  # fmt: skip
        assert converged.mean() > 0.5
        assert np.abs(undistorted[converged] - ours[converged]).max() < 1e-8


def test_mei_special_cases_are_radtan_and_ucm():
    """xi = 0 is RadTan with the same parameters; no distortion is UCM with alpha = xi / (1 +
    xi) and f = gamma / (1 + xi) (design.md), to rounding, inside and at the domains' edges."""
    from unicam import UCM, RadTan

    g = torch.Generator().manual_seed(0)
    points = torch.randn(5000, 3, dtype=F64, generator=g)
    k = (-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05)
    mei = Mei(458.654, 457.296, 367.215, 248.375, 0.0, *k, dtype=F64)
    radtan = RadTan(458.654, 457.296, 367.215, 248.375, *k, dtype=F64)
    a, va = mei.project(points)
    b, vb = radtan.project(points)
    assert torch.equal(va, vb) and 0 < va.double().mean() < 1
    torch.testing.assert_close(a[va], b[vb], rtol=1e-14, atol=1e-9)
    for xi in (0.5, 1.0, 2.5):
        mei = Mei(600.0, 610.0, 320.0, 240.0, xi, 0.0, 0.0, 0.0, 0.0, dtype=F64)
        ucm = UCM(600.0 / (1 + xi), 610.0 / (1 + xi), 320.0, 240.0, xi / (1 + xi), dtype=F64)
        a, va = mei.project(points)
        b, vb = ucm.project(points)
        # masks equal but within rounding of the unified limit, where the pixels run off as
        # 1 / margin and the two orders of one formula round apart (2.8e-13 relative seen)
        assert (va != vb).double().mean() < 1e-3
        both = va & vb
        torch.testing.assert_close(a[both], b[both], rtol=1e-12, atol=1e-9)
        pixels = torch.rand(5000, 2, dtype=F64, generator=g) * 4000 - 1500
        a, va = mei.unproject(pixels)
        b, vb = ucm.unproject(pixels)
        assert torch.equal(va, vb) and (xi <= 1 or 0 < va.double().mean() < 1)
        torch.testing.assert_close(a[va], b[vb], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# COLMAP's own numbers (tests/data/colmap/, computed by pycolmap 4.2.1)

COLMAP = json.loads(
    (Path(__file__).parent / "data" / "colmap" / "oracle_projections.json").read_text()
)


def colmap_row(model):
    return next(c for c in COLMAP["cameras"] if c["model"] == model)


def colmap_pairs(row, kind):
    """(inputs, outputs) of the row's ``project`` or ``unproject`` entries COLMAP answered,
    pixels moved to unicam's convention (COLMAP's top-left pixel centre is (0.5, 0.5))."""
    key_in, key_out = ("point", "pixel") if kind == "project" else ("pixel", "ray")
    entries = [e for e in row[kind] if e[key_out] is not None]
    inputs = torch.tensor([e[key_in] for e in entries], dtype=F64)
    outputs = torch.tensor([e[key_out] for e in entries], dtype=F64)
    if kind == "project":
        outputs = outputs - 0.5
    else:
        inputs = inputs - 0.5
        outputs = outputs / outputs.norm(dim=-1, keepdim=True)
    return inputs, outputs


def unicam_params(row, extra_zeros=0):
    fx, fy, cx, cy, *extra = row["params"]
    return [fx, fy, cx - 0.5, cy - 0.5, *extra, *[0.0] * extra_zeros]


# ------------------------------------------------------------------------------------------------
# OpenCV's full model against cv2.projectPoints and COLMAP's FULL_OPENCV

OPENCV_SPEC = next(spec for spec in SPECS if spec.model is OpenCV)


@settings(max_examples=40, deadline=None)
@given(data=st.data(), linear=linear_params, seed=seeds)
def test_opencv_projects_as_cv2_project_points(data, linear, seed):
    """The 12-coefficient distortion vector (CALIB_RATIONAL_MODEL | CALIB_THIN_PRISM_MODEL
    layout: k1 k2 p1 p2 k3 k4 k5 k6 s1 s2 s3 s4) is unicam's parameter order."""
    extra = data.draw(OPENCV_SPEC.extra(), label="extra")
    camera = OpenCV(*linear, *extra, dtype=F64)
    points = points_around(seed)
    pixels, valid = camera.project(points)
    expected, _ = cv2.projectPoints(
        points.numpy(), np.zeros(3), np.zeros(3), matrix(linear), np.array(extra, dtype=np.float64)
    )
    expected = torch.from_numpy(expected.reshape(-1, 2))
    error = ((pixels - expected).abs() / pixel_scale(expected))[valid]
    # relative: 6e-12 seen over 50 random cameras, next to a pole of the rational factor
    assert error.numel() == 0 or float(error.max()) < 2e-11
    front = points[:, 2] > 0
    theta = torch.atan2(points[:, :2].norm(dim=-1), points[:, 2])
    assert valid[front & (theta < 0.99 * opencv_half_angle(*extra))].all()
    assert not valid[~front].any()


def test_opencv_agrees_with_colmap_full_opencv_and_opencv():
    """COLMAP's FULL_OPENCV (ROS's rational calib8.ini) and OPENCV (EuRoC) rows: pixels to
    1e-9 px, rays to 1e-10, where unicam's domain holds (calib8.ini folds inside its bottom
    corners: COLMAP's rays there come from past the fold and do not project back)."""
    for model, zeros in (("FULL_OPENCV", 4), ("OPENCV", 8)):
        row = colmap_row(model)
        camera = OpenCV(*unicam_params(row, zeros), dtype=F64)
        points, expected = colmap_pairs(row, "project")
        pixels, valid = camera.project(points)
        assert valid.double().mean() > 0.5 and (model == "FULL_OPENCV" or valid.all())
        # relative: EuRoC's quintic term puts points near 90 degrees 1e10 px out
        error = (pixels[valid] - expected[valid]).abs() / pixel_scale(expected[valid])
        assert float(error.max()) < 1e-13
        pixels, expected = colmap_pairs(row, "unproject")
        rays, valid = camera.unproject(pixels)
        assert valid.double().mean() > 0.8 and (model == "FULL_OPENCV" or valid.all())
        # COLMAP's iterative undistortion stops at its own tolerance (1.9e-11 seen): the rays
        # agree to 1e-10, and unicam's come back to the pixel at least as closely as COLMAP's
        assert float((rays[valid] - expected[valid]).abs().max()) < 1e-10
        ours, _ = camera.project(rays[valid])
        theirs, _ = camera.project(expected[valid])
        ours = (ours - pixels[valid]).abs().amax(-1)
        theirs = (theirs - pixels[valid]).abs().amax(-1)
        assert (ours <= theirs + 1e-12).all() and float(ours.max()) < 1e-10
        # and where unicam says invalid, COLMAP's ray does not come back to the pixel
        back, _ = camera.project(expected[~valid])
        assert ((back - pixels[~valid]).abs().amax(-1) > 1e-3).all()


def test_opencv_special_case_is_radtan():
    g = torch.Generator().manual_seed(0)
    points = torch.randn(5000, 3, dtype=F64, generator=g)
    for k in ((-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05), (-0.5, 0.0, 0.005, 0.0)):
        opencv = OpenCV(458.654, 457.296, 367.215, 248.375, *k, *[0.0] * 8, dtype=F64)
        radtan = RadTan(458.654, 457.296, 367.215, 248.375, *k, dtype=F64)
        a, va = opencv.project(points)
        b, vb = radtan.project(points)
        assert torch.equal(va, vb) and va.any()
        torch.testing.assert_close(a[va], b[vb], rtol=1e-14, atol=1e-9)
        pixels = torch.rand(5000, 2, dtype=F64, generator=g) * 2000 - 600
        a, va = opencv.unproject(pixels)
        b, vb = radtan.unproject(pixels)
        assert (va != vb).double().mean() < 1e-3
        torch.testing.assert_close(a[va & vb], b[va & vb], rtol=0, atol=1e-12)


def test_opencv_domain_ending_at_a_pole():
    """k4 = -0.6 puts a pole of R at r = 1 / sqrt(0.6): the disc ends there, its image is the
    whole plane, every pixel unprojects inside it and round-trips; points past it are invalid."""
    camera = OpenCV(300.0, 300.0, 320.0, 240.0, *[0.0] * 5, -0.6, *[0.0] * 6, dtype=F64)
    pole = 1 / math.sqrt(0.6)
    r = torch.tensor([0.5, 0.9, 0.999, 0.999999, 1.000001, 1.5], dtype=F64) * pole
    points = torch.stack((r, torch.zeros_like(r), torch.ones_like(r)), -1)
    pixels, valid = camera.project(points)
    assert valid.tolist() == [True, True, True, True, False, False]
    rays, ray_valid = camera.unproject(pixels[valid])
    assert ray_valid.all()
    torch.testing.assert_close(rays, points[valid] / points[valid].norm(dim=-1, keepdim=True))
    far = torch.tensor([[320.0 + 3e3, 240.0], [320.0, 240.0 - 3e5]], dtype=F64)
    rays, ray_valid = camera.unproject(far)
    assert ray_valid.all()
    again, _ = camera.project(rays)
    torch.testing.assert_close(again, far, rtol=1e-9, atol=0)


# ------------------------------------------------------------------------------------------------
# FOV against COLMAP's FOV and the closed form


def test_fov_agrees_with_colmap():
    """COLMAP's FOV row (SVO's ATAN camera, w = 0.932): pixels to 1e-9 px, rays to 1e-12."""
    row = colmap_row("FOV")
    camera = FOV(*unicam_params(row), dtype=F64)
    points, expected = colmap_pairs(row, "project")
    pixels, valid = camera.project(points)
    # COLMAP projects points behind the camera too (as x / z): unicam's domain is z > 0
    front = points[:, 2] > 0
    assert torch.equal(valid, front)
    assert float((pixels[valid] - expected[valid]).abs().max()) < 1e-9
    pixels, expected = colmap_pairs(row, "unproject")
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    assert float((rays - expected).abs().max()) < 1e-12


def test_fov_is_exact_near_w_zero():
    """The closed form r_d = atan(2 r_u tan(w / 2)) / w in float64 for w from 1e-3 (where it is
    still accurate) up, and the pinhole at w = 0 with a finite gradient in w (zero: r_d is even
    in w). COLMAP's own small-w branch (w^2 < 1e-4) is 0.0245 px off at w = 0.0099, r_u = 1,
    f = 500 (checks_output/colmap_checks.txt); unicam is within 1e-12 px of the closed form."""
    r_u = torch.linspace(0.0, 3.0, 301, dtype=F64)
    points = torch.stack((r_u, torch.zeros_like(r_u), torch.ones_like(r_u)), -1)
    for w in (1e-3, 0.0099, 0.1, 0.932, 2.0, 3.0):
        camera = FOV(500.0, 500.0, 0.0, 0.0, w, dtype=F64)
        pixels, valid = camera.project(points)
        assert valid.all()
        exact = torch.atan(2 * r_u[1:] * math.tan(w / 2)) / w
        assert float((pixels[1:, 0] / 500 - exact).abs().max()) < 2e-15
        rays, ray_valid = camera.unproject(pixels)
        assert ray_valid.all()
        torch.testing.assert_close(rays, points / points.norm(dim=-1, keepdim=True))
    params = torch.tensor([500.0, 500.0, 0.0, 0.0, 0.0], dtype=F64, requires_grad=True)
    pixels, valid = FOV.from_params(params).project(points)
    expected, _ = Pinhole(500.0, 500.0, 0.0, 0.0, dtype=F64).project(points)
    assert valid.all() and torch.equal(pixels, expected)
    (grad,) = torch.autograd.grad(pixels.sum(), params)
    assert torch.isfinite(grad).all() and grad[4] == 0
    # and the series meets the closed form where they hand over (w = 1e-3)
    for w in (1e-3 * (1 - 1e-12), 1e-3):
        pixels, _ = FOV(500.0, 500.0, 0.0, 0.0, w, dtype=F64).project(points[1:])
        exact = torch.atan(2 * r_u[1:] * math.tan(w / 2)) / w
        assert float((pixels[:, 0] / 500 - exact).abs().max()) < 1e-14


# ------------------------------------------------------------------------------------------------
# THIN_PRISM_FISHEYE against COLMAP


def test_thin_prism_fisheye_agrees_with_colmap():
    """COLMAP's THIN_PRISM_FISHEYE row (TUM-VI's KB4 with tangential and prism terms): pixels
    to 1e-9 px for every point COLMAP projects (in front of the camera; unicam goes on past 90
    degrees), rays to 1e-10 where COLMAP's are in front (COLMAP's unprojection goes through
    the pinhole plane, so its rays past 90 degrees point the wrong way)."""
    row = colmap_row("THIN_PRISM_FISHEYE")
    camera = ThinPrismFisheye(*unicam_params(row), dtype=F64)
    points, expected = colmap_pairs(row, "project")
    pixels, valid = camera.project(points)
    assert valid.all()
    assert float((pixels - expected).abs().max()) < 1e-9
    pixels, expected = colmap_pairs(row, "unproject")
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    front = rays[:, 2] > 1e-6
    assert 0.5 < front.double().mean() < 1
    # COLMAP's iteration stops at its own tolerance (5e-12 seen): unicam's rays come back to
    # the pixel at least as closely as COLMAP's
    assert float((rays[front] - expected[front]).abs().max()) < 1e-10
    ours, _ = camera.project(rays[front])
    theirs, _ = camera.project(expected[front])
    ours = (ours - pixels[front]).abs().amax(-1)
    theirs = (theirs - pixels[front]).abs().amax(-1)
    assert (ours <= theirs + 1e-12).all() and float(ours.max()) < 1e-10


def test_thin_prism_fisheye_without_prism_is_kb4():
    from unicam import KB4

    g = torch.Generator().manual_seed(0)
    points = torch.randn(5000, 3, dtype=F64, generator=g)
    k1, k2, k3, k4 = (-0.00676, 0.04517, -0.04352, 0.00837)
    tpf = ThinPrismFisheye(286.6, 286.5, 422.3, 395.2, k1, k2, 0, 0, k3, k4, 0, 0, dtype=F64)
    kb4 = KB4(286.6, 286.5, 422.3, 395.2, k1, k2, k3, k4, dtype=F64)
    a, va = tpf.project(points)
    b, vb = kb4.project(points)
    assert (va != vb).double().mean() < 1e-3 and va.any()
    torch.testing.assert_close(a[va & vb], b[va & vb], rtol=1e-13, atol=1e-9)
    pixels = torch.rand(5000, 2, dtype=F64, generator=g) * 900
    a, va = tpf.unproject(pixels)
    b, vb = kb4.unproject(pixels)
    assert (va != vb).double().mean() < 1e-3
    torch.testing.assert_close(a[va & vb], b[va & vb], rtol=0, atol=1e-11)


# ------------------------------------------------------------------------------------------------
# RAD_TAN_THIN_PRISM_FISHEYE against COLMAP and Project Aria

RTTP_SPEC = next(spec for spec in SPECS if spec.model is RadTanThinPrismFisheye)


def colmap_rad_tan_thin_prism_fisheye(params, points):
    """COLMAP's ``RadTanThinPrismFisheyeModel::ImgFromCam`` (src/colmap/sensor/models.h, 2024)
    transcribed in numpy: ``FisheyeFromNormal`` (theta = atan of the pinhole radius), then
    ``Distortion`` and ``ImgFromFisheye``; pixels in COLMAP's convention (the top-left pixel's
    centre at (0.5, 0.5)), and whether COLMAP projects the point (w > eps)."""
    fx, fy, cx, cy, *extra = (float(v) for v in params)
    radial, (p0, p1, s0, s1, s2, s3) = extra[:6], extra[6:]
    u, v, w = np.asarray(points, dtype=np.float64).T
    ok = w > np.finfo(np.float64).eps
    w = np.where(ok, w, 1.0)
    a, b = u / w, v / w
    r = np.sqrt(a * a + b * b)
    big = r > np.finfo(np.float64).eps
    scale = np.where(big, np.arctan(r) / np.where(big, r, 1.0), 1.0)
    uu, vv = a * scale, b * scale
    theta2 = uu * uu + vv * vv
    th_radial, theta_power = np.ones_like(theta2), np.ones_like(theta2)
    for k in radial:
        theta_power = theta_power * theta2
        th_radial = th_radial + k * theta_power
    x, y = th_radial * uu, th_radial * vv
    x2, y2, xy = x * x, y * y, x * y
    r2 = x2 + y2
    r4 = r2 * r2
    dx_tang = 2 * p1 * xy + p0 * (r2 + 2 * x2)
    dy_tang = 2 * p0 * xy + p1 * (r2 + 2 * y2)
    x_distorted = x + dx_tang + s0 * r2 + s1 * r4
    y_distorted = y + dy_tang + s2 * r2 + s3 * r4
    return np.stack((fx * x_distorted + cx, fy * y_distorted + cy), -1), ok


def aria_fisheye_rad_tan_thin_prism(params, points):
    """projectaria_tools' ``FisheyeRadTanThinPrism::project`` (FisheyeRadTanThinPrism.h) in
    its vector form, with one focal length (Aria's files: ``f, cx, cy, k0..k5, p0, p1,
    s0..s3``); Aria's pixels, the top-left pixel's centre at (0, 0) as unicam's."""
    f, cx, cy, *extra = (float(v) for v in params)
    k, p, s = np.array(extra[:6]), np.array(extra[6:8]), np.array(extra[8:])
    points = np.asarray(points, dtype=np.float64)
    ab = points[:, :2] / points[:, 2:]
    r = np.linalg.norm(ab, axis=-1)
    th = np.arctan(r)
    th_radial = 1 + sum(k[i] * th ** (2 * i + 2) for i in range(6))
    th_divr = np.where(r < np.finfo(np.float64).eps, 1.0, th / np.where(r > 0, r, 1.0))
    xr_yr = (th_radial * th_divr)[:, None] * ab
    norm2 = (xr_yr**2).sum(-1)
    uv = xr_yr + 2 * (xr_yr @ p)[:, None] * xr_yr + norm2[:, None] * p
    uv[:, 0] += s[0] * norm2 + s[1] * norm2**2
    uv[:, 1] += s[2] * norm2 + s[3] * norm2**2
    return f * uv + np.array([cx, cy])


@settings(max_examples=60, deadline=None)
@given(data=st.data(), linear=linear_params, seed=seeds)
def test_rad_tan_thin_prism_fisheye_projects_as_colmap(data, linear, seed):
    """Random cameras (the Spec's coefficients: Aria-sized tangential and prism terms) and
    points all around: unicam's pixels are COLMAP's formula's to 1e-9 px wherever unicam's
    mask holds and the point is in front (COLMAP's atan(r) is theta there), and the mask holds
    up to the domain's half-angle."""
    extra = data.draw(RTTP_SPEC.extra(), label="extra")
    fx, fy, cx, cy = linear
    camera = RadTanThinPrismFisheye(*linear, *extra, dtype=F64)
    points = points_around(seed)
    pixels, valid = camera.project(points)
    expected, front = colmap_rad_tan_thin_prism_fisheye(
        (fx, fy, cx + 0.5, cy + 0.5, *extra), points
    )
    expected = torch.from_numpy(expected) - 0.5
    both = valid & torch.from_numpy(front)
    assert both.any()
    assert float((pixels - expected)[both].abs().max()) < 1e-9
    theta = torch.atan2(points[:, :2].norm(dim=-1), points[:, 2])
    assert valid[theta < (1 - 1e-9) * rttp_half_angle(*extra)].all()


def test_rad_tan_thin_prism_fisheye_on_arias_calibrations():
    """Project Aria's own SLAM and RGB calibrations (projectaria_tools' mps_sample): unicam's
    pixels are projectaria_tools' formula's and COLMAP's to 1e-9 px over each camera's image,
    and every pixel of the image circle comes back from its ray. The SLAM camera's d(theta)
    folds at 101 degrees, inside its image's corners; the RGB's grows up to 180."""
    for params, (width, height) in ((ARIA_SLAM_LEFT, (640, 480)), (ARIA_RGB, (2880, 2880))):
        camera = RadTanThinPrismFisheye(*params, size=(width, height), dtype=F64)
        u, v = torch.meshgrid(
            torch.linspace(0, width - 1, 41, dtype=F64),
            torch.linspace(0, height - 1, 31, dtype=F64),
            indexing="xy",
        )
        rays, valid = camera.unproject(torch.stack((u, v), -1).reshape(-1, 2))
        centre = torch.tensor(params[2:4], dtype=F64)
        radius = torch.stack((u, v), -1).reshape(-1, 2).sub(centre).norm(dim=-1)
        assert valid[radius < min(width, height) / 2].all() and valid.double().mean() > 0.98
        points = rays[valid & (rays[:, 2] > 0.01)] * 3.0
        pixels, ok = camera.project(points)
        assert ok.all()
        aria = aria_fisheye_rad_tan_thin_prism((params[0], *params[2:]), points.numpy())
        assert float((pixels - torch.from_numpy(aria)).abs().max()) < 1e-9
        colmap, _ = colmap_rad_tan_thin_prism_fisheye(
            (params[0], params[1], params[2] + 0.5, params[3] + 0.5, *params[4:]), points.numpy()
        )
        assert float((pixels - torch.from_numpy(colmap - 0.5)).abs().max()) < 1e-9


def test_rad_tan_thin_prism_fisheye_agrees_with_colmap():
    """COLMAP's RAD_TAN_THIN_PRISM_FISHEYE row (pycolmap 4.2.1; Aria-sized made-up terms):
    pixels to 1e-9 px for every point COLMAP projects, and rays where COLMAP's are in front
    coming back to their pixel at least as closely as COLMAP's own."""
    row = colmap_row("RAD_TAN_THIN_PRISM_FISHEYE")
    camera = RadTanThinPrismFisheye(*unicam_params(row), dtype=F64)
    points, expected = colmap_pairs(row, "project")
    pixels, valid = camera.project(points)
    assert valid.all()
    assert float((pixels - expected).abs().max()) < 1e-9
    pixels, expected = colmap_pairs(row, "unproject")
    rays, valid = camera.unproject(pixels)
    assert valid.all()
    front = rays[:, 2] > 1e-6
    assert front.double().mean() > 0.5
    # COLMAP's iteration stops at its own tolerance (5e-11 seen)
    assert float((rays[front] - expected[front]).abs().max()) < 1e-9
    ours, _ = camera.project(rays[front])
    theirs, _ = camera.project(expected[front])
    ours = (ours - pixels[front]).abs().amax(-1)
    theirs = (theirs - pixels[front]).abs().amax(-1)
    assert (ours <= theirs + 1e-12).all() and float(ours.max()) < 1e-10


def test_rad_tan_thin_prism_fisheye_is_kb4_without_the_last_terms():
    """k4 = k5 = 0 and no tangential and prism terms: KB4 with k1..k4 = k0..k3; and its
    tangential terms are not ThinPrismFisheye's (they act on the radially distorted point)."""
    from unicam import KB4

    g = torch.Generator().manual_seed(0)
    points = torch.randn(5000, 3, dtype=F64, generator=g)
    k = (-0.00676, 0.04517, -0.04352, 0.00837)
    rttp = RadTanThinPrismFisheye(286.6, 286.5, 422.3, 395.2, *k, 0, 0, *[0] * 6, dtype=F64)
    kb4 = KB4(286.6, 286.5, 422.3, 395.2, *k, dtype=F64)
    a, va = rttp.project(points)
    b, vb = kb4.project(points)
    assert torch.equal(va, vb) and va.any()
    torch.testing.assert_close(a[va], b[vb], rtol=1e-14, atol=1e-9)
    pixels = torch.rand(5000, 2, dtype=F64, generator=g) * 900
    a, va = rttp.unproject(pixels)
    b, vb = kb4.unproject(pixels)
    assert (va != vb).double().mean() < 1e-3
    torch.testing.assert_close(a[va & vb], b[va & vb], rtol=0, atol=1e-11)
    # p0 is ThinPrismFisheye's p2, but on the radially distorted point: pixels apart where the
    # radial factor is not 1 (here 0.9 at 45 degrees: 0.04 px)
    k = (-0.16, 0.0, 0.0, 0.0)
    tangential = RadTanThinPrismFisheye(300, 300, 0, 0, *k, 0, 0, 1e-3, 0, *[0] * 4, dtype=F64)
    tpf = ThinPrismFisheye(300, 300, 0, 0, k[0], k[1], 0, 1e-3, k[2], k[3], 0, 0, dtype=F64)
    point = torch.tensor([[1.0, 0.0, 1.0]], dtype=F64)
    assert float((tangential.project(point)[0] - tpf.project(point)[0]).abs().max()) > 0.03
