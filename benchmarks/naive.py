"""The naive baseline: each model's formula the way research code usually writes it.

Plain tensor expressions for one camera, straight from the papers (design.md has the
formulas): no input checks, no broadcasting rules beyond torch's own, no care for NaN. Values
are computed on every input and the validity mask is computed separately, after the fact, so
invalid entries may hold inf or NaN, and so may their gradients. The iterative unprojections
(KB4, RadTan) run a fixed number of plain iterations, as OpenCV does, with autograd through
every iteration.

Every function takes ``params``, a ``(P,)`` tensor in unicam's order ``[fx, fy, cx, cy, *extra]``,
and points ``(..., 3)`` or pixels ``(..., 2)``; it returns ``(pixels (..., 2), valid (...))`` or
``(rays (..., 3), valid (...))`` like unicam. These are the benchmark's baseline and, in
tests/test_benchmark_naive.py, an independent oracle of the same formulas.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# OpenCV's cv2.fisheye.undistortPoints runs up to 10 Newton steps (the T265's corners converge
# in 6); its undistortPoints runs a fixed-point iteration, 5 steps by default, which leaves
# EuRoC's corners 0.3 px off. 13 steps bring them within 5e-5 px (float32's resolution at
# 750 px), the accuracy unicam's solver delivers, so the two are timed for the same answer.
KB4_ITERATIONS = 10
RADTAN_ITERATIONS = 13
OPENCV_ITERATIONS = 20  # the rational terms converge more slowly: 20 steps reach 1e-9 at EuRoC


def _w1(alpha):
    return torch.where(alpha <= 0.5, alpha / (1 - alpha), (1 - alpha) / alpha)


def pinhole_project(params, points):
    fx, fy, cx, cy = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    u = fx * x / z + cx
    v = fy * y / z + cy
    return torch.stack([u, v], dim=-1), z > 0


def pinhole_unproject(params, pixels):
    fx, fy, cx, cy = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    rays = F.normalize(torch.stack([mx, my, torch.ones_like(mx)], dim=-1), dim=-1)
    return rays, torch.ones_like(mx, dtype=torch.bool)


def ucm_project(params, points):
    fx, fy, cx, cy, alpha = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    d = torch.sqrt(x**2 + y**2 + z**2)
    denominator = alpha * d + (1 - alpha) * z
    u = fx * x / denominator + cx
    v = fy * y / denominator + cy
    valid = z > -_w1(alpha) * d
    return torch.stack([u, v], dim=-1), valid


def ucm_unproject(params, pixels):
    fx, fy, cx, cy, alpha = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    r2 = mx**2 + my**2
    mz = (1 - alpha**2 * r2) / (alpha * torch.sqrt(1 - (2 * alpha - 1) * r2) + 1 - alpha)
    rays = F.normalize(torch.stack([mx, my, mz], dim=-1), dim=-1)
    valid = (alpha <= 0.5) | (r2 <= 1 / (2 * alpha - 1))
    return rays, valid


def eucm_project(params, points):
    fx, fy, cx, cy, alpha, beta = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    d = torch.sqrt(beta * (x**2 + y**2) + z**2)
    denominator = alpha * d + (1 - alpha) * z
    u = fx * x / denominator + cx
    v = fy * y / denominator + cy
    valid = z > -_w1(alpha) * d
    return torch.stack([u, v], dim=-1), valid


def eucm_unproject(params, pixels):
    fx, fy, cx, cy, alpha, beta = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    r2 = mx**2 + my**2
    mz = (1 - beta * alpha**2 * r2) / (
        alpha * torch.sqrt(1 - (2 * alpha - 1) * beta * r2) + 1 - alpha
    )
    rays = F.normalize(torch.stack([mx, my, mz], dim=-1), dim=-1)
    valid = (alpha <= 0.5) | (r2 <= 1 / ((2 * alpha - 1) * beta))
    return rays, valid


def ds_project(params, points):
    fx, fy, cx, cy, xi, alpha = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    d1 = torch.sqrt(x**2 + y**2 + z**2)
    k = xi * d1 + z
    d2 = torch.sqrt(x**2 + y**2 + k**2)
    denominator = alpha * d2 + (1 - alpha) * k
    u = fx * x / denominator + cx
    v = fy * y / denominator + cy
    valid = k > -_w1(alpha) * d2
    return torch.stack([u, v], dim=-1), valid


def ds_unproject(params, pixels):
    fx, fy, cx, cy, xi, alpha = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    r2 = mx**2 + my**2
    mz = (1 - alpha**2 * r2) / (alpha * torch.sqrt(1 - (2 * alpha - 1) * r2) + 1 - alpha)
    s = (mz * xi + torch.sqrt(mz**2 + (1 - xi**2) * r2)) / (mz**2 + r2)
    rays = torch.stack([s * mx, s * my, s * mz - xi], dim=-1)
    valid = (alpha <= 0.5) | (r2 <= 1 / (2 * alpha - 1))
    return rays, valid


def kb4_project(params, points):
    fx, fy, cx, cy, k1, k2, k3, k4 = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    r = torch.sqrt(x**2 + y**2)
    theta = torch.atan2(r, z)
    theta2 = theta**2
    d = theta * (1 + k1 * theta2 + k2 * theta2**2 + k3 * theta2**3 + k4 * theta2**4)
    u = fx * d * x / r + cx
    v = fy * d * y / r + cy
    return torch.stack([u, v], dim=-1), r > 0


def kb4_unproject(params, pixels):
    fx, fy, cx, cy, k1, k2, k3, k4 = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    r = torch.sqrt(mx**2 + my**2)
    theta = r
    for _ in range(KB4_ITERATIONS):  # Newton on d(theta) = r
        theta2 = theta**2
        d = theta * (1 + k1 * theta2 + k2 * theta2**2 + k3 * theta2**3 + k4 * theta2**4)
        slope = 1 + 3 * k1 * theta2 + 5 * k2 * theta2**2 + 7 * k3 * theta2**3 + 9 * k4 * theta2**4
        theta = theta - (d - r) / slope
    scale = torch.sin(theta) / r
    rays = torch.stack([mx * scale, my * scale, torch.cos(theta)], dim=-1)
    return rays, (theta >= 0) & (theta < torch.pi)


def radtan_project(params, points):
    fx, fy, cx, cy, k1, k2, p1, p2 = params
    x = points[..., 0] / points[..., 2]
    y = points[..., 1] / points[..., 2]
    r2 = x**2 + y**2
    radial = 1 + k1 * r2 + k2 * r2**2
    mx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2)
    my = y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y
    return torch.stack([fx * mx + cx, fy * my + cy], dim=-1), points[..., 2] > 0


def _radtan_undistort(x0, y0, k1, k2, p1, p2):
    """OpenCV's fixed-point iteration (undistortPoints, and cv2.omnidir's for Mei)."""
    x, y = x0, y0
    for _ in range(RADTAN_ITERATIONS):
        r2 = x**2 + y**2
        radial = 1 + k1 * r2 + k2 * r2**2
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x**2)
        dy = p1 * (r2 + 2 * y**2) + 2 * p2 * x * y
        x = (x0 - dx) / radial
        y = (y0 - dy) / radial
    return x, y


def radtan_unproject(params, pixels):
    fx, fy, cx, cy, k1, k2, p1, p2 = params
    x, y = _radtan_undistort((pixels[..., 0] - cx) / fx, (pixels[..., 1] - cy) / fy, k1, k2, p1, p2)
    rays = F.normalize(torch.stack([x, y, torch.ones_like(x)], dim=-1), dim=-1)
    return rays, torch.ones_like(x, dtype=torch.bool)


def mei_project(params, points):
    fx, fy, cx, cy, xi, k1, k2, p1, p2 = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    d = torch.sqrt(x**2 + y**2 + z**2)
    x, y = x / (z + xi * d), y / (z + xi * d)
    r2 = x**2 + y**2
    radial = 1 + k1 * r2 + k2 * r2**2
    mx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2)
    my = y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y
    valid = z > -torch.minimum(xi, 1 / xi) * d
    return torch.stack([fx * mx + cx, fy * my + cy], dim=-1), valid


def mei_unproject(params, pixels):
    fx, fy, cx, cy, xi, k1, k2, p1, p2 = params
    x, y = _radtan_undistort((pixels[..., 0] - cx) / fx, (pixels[..., 1] - cy) / fy, k1, k2, p1, p2)
    r2 = x**2 + y**2
    s = (xi + torch.sqrt(1 + (1 - xi**2) * r2)) / (1 + r2)  # Mei's unprojection
    rays = torch.stack([s * x, s * y, s - xi], dim=-1)
    return rays, 1 + (1 - xi**2) * r2 > 0


def _opencv_distort(k, x, y):
    k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4 = k
    r2 = x**2 + y**2
    radial = (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) / (1 + k4 * r2 + k5 * r2**2 + k6 * r2**3)
    mx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2) + s1 * r2 + s2 * r2**2
    my = y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y + s3 * r2 + s4 * r2**2
    return mx, my, radial


def opencv_project(params, points):
    fx, fy, cx, cy, *k = params
    x = points[..., 0] / points[..., 2]
    y = points[..., 1] / points[..., 2]
    mx, my, _ = _opencv_distort(k, x, y)
    return torch.stack([fx * mx + cx, fy * my + cy], dim=-1), points[..., 2] > 0


def opencv_unproject(params, pixels):
    fx, fy, cx, cy, *k = params
    x0 = (pixels[..., 0] - cx) / fx
    y0 = (pixels[..., 1] - cy) / fy
    x, y = x0, y0
    for _ in range(OPENCV_ITERATIONS):  # cv2.undistortPoints' fixed-point iteration
        mx, my, radial = _opencv_distort(k, x, y)
        x = (x0 - (mx - x * radial)) / radial
        y = (y0 - (my - y * radial)) / radial
    rays = F.normalize(torch.stack([x, y, torch.ones_like(x)], dim=-1), dim=-1)
    return rays, torch.ones_like(x, dtype=torch.bool)


def fov_project(params, points):
    fx, fy, cx, cy, w = params
    x = points[..., 0] / points[..., 2]
    y = points[..., 1] / points[..., 2]
    r_u = torch.sqrt(x**2 + y**2)
    factor = torch.atan(2 * r_u * torch.tan(w / 2)) / (w * r_u)  # NaN at w = 0 or r_u = 0
    return torch.stack([fx * x * factor + cx, fy * y * factor + cy], dim=-1), points[..., 2] > 0


def fov_unproject(params, pixels):
    fx, fy, cx, cy, w = params
    mx = (pixels[..., 0] - cx) / fx
    my = (pixels[..., 1] - cy) / fy
    r_d = torch.sqrt(mx**2 + my**2)
    factor = torch.tan(r_d * w) / (2 * r_d * torch.tan(w / 2))
    rays = F.normalize(torch.stack([mx * factor, my * factor, torch.ones_like(mx)], dim=-1), dim=-1)
    return rays, r_d * w < torch.pi / 2


def thin_prism_fisheye_project(params, points):
    fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1 = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    rho = torch.sqrt(x**2 + y**2)
    theta = torch.atan2(rho, z)
    x, y = x * theta / rho, y * theta / rho
    r2 = x**2 + y**2
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3 + k4 * r2**4
    mx = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2) + sx1 * r2
    my = y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y + sy1 * r2
    return torch.stack([fx * mx + cx, fy * my + cy], dim=-1), theta < torch.pi


def thin_prism_fisheye_unproject(params, pixels):
    fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, sx1, sy1 = params
    x0 = (pixels[..., 0] - cx) / fx
    y0 = (pixels[..., 1] - cy) / fy
    x, y = x0, y0
    for _ in range(OPENCV_ITERATIONS):  # plain Newton (the fisheye's corners need it)
        r2 = x**2 + y**2
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3 + k4 * r2**4
        slope = k1 + 2 * k2 * r2 + 3 * k3 * r2**2 + 4 * k4 * r2**3
        ex = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x**2) + sx1 * r2 - x0
        ey = y * radial + p1 * (r2 + 2 * y**2) + 2 * p2 * x * y + sy1 * r2 - y0
        j11 = radial + 2 * x**2 * slope + 2 * p1 * y + 6 * p2 * x + 2 * x * sx1
        j12 = 2 * x * y * slope + 2 * p1 * x + 2 * p2 * y + 2 * y * sx1
        j21 = 2 * x * y * slope + 2 * p1 * x + 2 * p2 * y + 2 * x * sy1
        j22 = radial + 2 * y**2 * slope + 6 * p1 * y + 2 * p2 * x + 2 * y * sy1
        det = j11 * j22 - j12 * j21
        x, y = x - (j22 * ex - j12 * ey) / det, y - (j11 * ey - j21 * ex) / det
    theta = torch.sqrt(x**2 + y**2)
    scale = torch.sin(theta) / theta
    rays = torch.stack([x * scale, y * scale, torch.cos(theta)], dim=-1)
    return rays, theta < torch.pi


def rad_tan_thin_prism_fisheye_project(params, points):
    fx, fy, cx, cy, k0, k1, k2, k3, k4, k5, p0, p1, s0, s1, s2, s3 = params
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    rho = torch.sqrt(x**2 + y**2)
    theta = torch.atan2(rho, z)
    t2 = theta**2
    d = theta * (1 + k0 * t2 + k1 * t2**2 + k2 * t2**3 + k3 * t2**4 + k4 * t2**5 + k5 * t2**6)
    x, y = x * d / rho, y * d / rho
    r2 = x**2 + y**2
    mx = x + 2 * p1 * x * y + p0 * (r2 + 2 * x**2) + s0 * r2 + s1 * r2**2
    my = y + 2 * p0 * x * y + p1 * (r2 + 2 * y**2) + s2 * r2 + s3 * r2**2
    return torch.stack([fx * mx + cx, fy * my + cy], dim=-1), theta < torch.pi


def rad_tan_thin_prism_fisheye_unproject(params, pixels):
    fx, fy, cx, cy, k0, k1, k2, k3, k4, k5, p0, p1, s0, s1, s2, s3 = params
    x0 = (pixels[..., 0] - cx) / fx
    y0 = (pixels[..., 1] - cy) / fy
    x, y = x0, y0
    for _ in range(RADTAN_ITERATIONS):  # Newton on the tangential and prism terms
        r2 = x**2 + y**2
        ex = x + 2 * p1 * x * y + p0 * (r2 + 2 * x**2) + s0 * r2 + s1 * r2**2 - x0
        ey = y + 2 * p0 * x * y + p1 * (r2 + 2 * y**2) + s2 * r2 + s3 * r2**2 - y0
        gx, gy = 2 * (s0 + 2 * s1 * r2), 2 * (s2 + 2 * s3 * r2)
        j11 = 1 + 2 * p1 * y + 6 * p0 * x + x * gx
        j12 = 2 * p1 * x + 2 * p0 * y + y * gx
        j21 = 2 * p1 * x + 2 * p0 * y + x * gy
        j22 = 1 + 6 * p1 * y + 2 * p0 * x + y * gy
        det = j11 * j22 - j12 * j21
        x, y = x - (j22 * ex - j12 * ey) / det, y - (j11 * ey - j21 * ex) / det
    r = torch.sqrt(x**2 + y**2)
    theta = r
    for _ in range(KB4_ITERATIONS):  # then Newton on d(theta) = r
        t2 = theta**2
        d = theta * (1 + k0 * t2 + k1 * t2**2 + k2 * t2**3 + k3 * t2**4 + k4 * t2**5 + k5 * t2**6)
        slope = (
            1 + 3 * k0 * t2 + 5 * k1 * t2**2 + 7 * k2 * t2**3
            + 9 * k3 * t2**4 + 11 * k4 * t2**5 + 13 * k5 * t2**6
        )  # fmt: skip
        theta = theta - (d - r) / slope
    scale = torch.sin(theta) / r
    rays = torch.stack([x * scale, y * scale, torch.cos(theta)], dim=-1)
    return rays, (theta >= 0) & (theta < torch.pi)


# model name -> (project, unproject)
NAIVE = {
    "pinhole": (pinhole_project, pinhole_unproject),
    "ucm": (ucm_project, ucm_unproject),
    "eucm": (eucm_project, eucm_unproject),
    "ds": (ds_project, ds_unproject),
    "kb4": (kb4_project, kb4_unproject),
    "radtan": (radtan_project, radtan_unproject),
    "mei": (mei_project, mei_unproject),
    "opencv": (opencv_project, opencv_unproject),
    "fov": (fov_project, fov_unproject),
    "thin_prism_fisheye": (thin_prism_fisheye_project, thin_prism_fisheye_unproject),
    "rad_tan_thin_prism_fisheye": (
        rad_tan_thin_prism_fisheye_project,
        rad_tan_thin_prism_fisheye_unproject,
    ),
}
