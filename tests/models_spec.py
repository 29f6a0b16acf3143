"""What the generic tests need to know about each model, written independently of unicam's code.

For every model: a hypothesis strategy over its whole admissible parameter range (for the
polynomial models, over realistic coefficients), the half-angle of its projection domain and the
squared radius of its unprojection domain (in closed form, or with numpy for the polynomial
models: np.roots for KB4, sign changes on a dense grid and plain forward evaluation for RadTan;
the oracles the masks are checked against), and a reference calibration (EuRoC cam0 from
design.md; the T265 for KB4).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from hypothesis import strategies as st

from unicam import (
    DS,
    EUCM,
    FOV,
    KB4,
    UCM,
    Mei,
    OpenCV,
    Pinhole,
    RadTan,
    RadTanThinPrismFisheye,
    ThinPrismFisheye,
)

F64 = torch.float64


def _w1(alpha: float) -> float:
    return alpha / (1 - alpha) if alpha <= 0.5 else (1 - alpha) / alpha


def ucm_half_angle(alpha: float) -> float:
    # z > -w1 d on the unit sphere: cos(theta) > -w1
    return math.acos(-_w1(alpha))


def eucm_half_angle(alpha: float, beta: float) -> float:
    # cos(t) = -w1 sqrt(beta sin^2 t + cos^2 t) solved for t in (pi/2, pi]
    w1 = _w1(alpha)
    return math.pi - math.atan2(math.sqrt(max(0.0, 1 - w1 * w1)), w1 * math.sqrt(beta))


def ds_half_angle(xi: float, alpha: float) -> float:
    # k = xi + cos t, d2 = sqrt(sin^2 t + k^2); boundary k = -w1 d2, i.e.
    # cos t + c sin t = -xi with c = w1 / sqrt(1 - w1^2).
    w1 = _w1(alpha)
    if w1 >= 1:
        return math.pi
    c = w1 / math.sqrt(1 - w1 * w1)
    # cos t + c sin t = R cos(t - atan c), R = sqrt(1 + c^2): t = atan c + acos(-xi / R), with
    # acos(-xi / R) = atan2(sqrt(R^2 - xi^2), -xi) and R^2 - xi^2 = (1 - xi)(1 + xi) + c^2,
    # which keeps its digits at xi = -1 and tiny alpha (acos next to 1 loses them all).
    return min(math.pi, math.atan(c) + math.atan2(math.sqrt((1 - xi) * (1 + xi) + c * c), -xi))


def unified_r2_max(alpha: float, beta: float = 1.0) -> float:
    return math.inf if alpha <= 0.5 else 1.0 / ((2 * alpha - 1) * beta)


def smallest_positive_root(ascending, top):
    """The smallest real root in (0, top] of the polynomial sum c_i x^i (numpy), or None.

    In the variable w = x / top, leading terms below 1e-15 of the largest coefficient cannot
    move a root in (0, 1] measurably, and left in they make np.roots' companion matrix blow up
    (a k4 of 1e-246 puts a spurious root at 1e243 and loses the real one).
    """
    scaled = np.asarray(ascending, dtype=float) * top ** np.arange(len(ascending))
    keep = np.nonzero(np.abs(scaled) > 1e-15 * np.abs(scaled).max())[0]
    coeffs = scaled[: keep[-1] + 1][::-1]
    if len(coeffs) < 2:
        return None
    roots = np.roots(coeffs)
    real = roots[np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots))].real
    real = real[(real > 0) & (real <= 1)]
    return float(real.min()) * top if len(real) else None


def kb4_d(theta: float, k1: float, k2: float, k3: float, k4: float) -> float:
    t2 = theta * theta
    return theta * (1 + k1 * t2 + k2 * t2**2 + k3 * t2**3 + k4 * t2**4)


def kb4_half_angle(k1: float, k2: float, k3: float, k4: float) -> float:
    # d'(theta) = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 + 9 k4 s^4 with s = theta^2: its first
    # positive root within (0, pi^2] is where the distorted radius stops growing
    s = smallest_positive_root([1.0, 3 * k1, 5 * k2, 7 * k3, 9 * k4], math.pi**2)
    return math.pi if s is None else math.sqrt(s)


def kb4_r2_max(*k: float) -> float:
    return kb4_d(kb4_half_angle(*k), *k) ** 2


# RadTan: the distortion is the gradient of (s + k1 s^2 / 2 + k2 s^3 / 3) / 2 + (p1 y + p2 x) s,
# so its Jacobian is symmetric; its eigenvalues are at least min(1 + k1 s + k2 s^2,
# 1 + 3 k1 s + 5 k2 s^2) - 6 |p| sqrt(s). The model's domain is the disk where that bound is
# positive, capped at r = eps^-1/2 = 2^26 in float64.
RADTAN_CAP = 2.0**26


def radtan_distort(k1, k2, p1, p2, x, y):
    s = x * x + y * y
    radial = 1 + k1 * s + k2 * s * s
    return (
        x * radial + 2 * p1 * x * y + p2 * (s + 2 * x * x),
        y * radial + p1 * (s + 2 * y * y) + 2 * p2 * x * y,
    )


def radtan_r_max(k1: float, k2: float, p1: float, p2: float) -> float:
    """The first r where the eigenvalue bound reaches zero, by sign changes on a dense grid."""
    a = 6 * math.hypot(p1, p2)
    r = np.concatenate(([0.0], np.geomspace(1e-4, RADTAN_CAP, 200_001)))
    best = math.inf
    for b, c in ((k1, k2), (3 * k1, 5 * k2)):

        def g(r, b=b, c=c):
            return 1 - a * r + b * r**2 + c * r**4

        bad = np.nonzero(g(r) <= 0)[0]
        if len(bad):
            lo, hi = r[bad[0] - 1], r[bad[0]]
            for _ in range(100):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if g(mid) > 0 else (lo, mid)
            best = min(best, hi)
    return best


def radtan_half_angle(*k: float) -> float:
    return math.atan(min(radtan_r_max(*k), RADTAN_CAP))


def _radtan_boundary(k, count=4096, r=None):
    """The image of the domain's edge circle (radius ``r``, RadTan's ``r_max`` unless given):
    angles psi, points (mx, my), their azimuths."""
    r = radtan_r_max(*k) if r is None else r
    psi = np.linspace(-math.pi, math.pi, count + 1)
    mx, my = radtan_distort(*k, r * np.cos(psi), r * np.sin(psi))
    azimuth = np.unwrap(np.arctan2(my, mx))
    # the edge must wind once around the centre, monotonically, for "along phi" to be defined
    assert np.all(np.diff(azimuth) > 0) and abs(azimuth[-1] - azimuth[0] - 2 * math.pi) < 1e-9
    return r, psi, azimuth


def radtan_r2_max(*k: float, r=None) -> float:
    """The largest circle inside the unprojection domain (inf with no finite edge); the image
    of the disk of radius ``r`` if given."""
    r = radtan_r_max(*k) if r is None else r
    if r >= RADTAN_CAP:
        return math.inf
    r, psi, _ = _radtan_boundary(k, r=r)
    mx, my = radtan_distort(*k, r * np.cos(psi), r * np.sin(psi))
    return float((mx * mx + my * my).min())


def radtan_r2_along(*args, r=None) -> np.ndarray:
    """The squared radius of the unprojection domain along each azimuth phi (last argument);
    of the image of the disk of radius ``r`` if given."""
    *k, phi = args
    phi = np.asarray(phi, dtype=float)
    r = radtan_r_max(*k) if r is None else r
    if r >= RADTAN_CAP:
        return np.full(phi.shape, math.inf)
    r, psi, azimuth = _radtan_boundary(k, r=r)
    # the psi whose image has azimuth phi: bracket on the grid, then bisection
    target = np.mod(phi - azimuth[0], 2 * math.pi) + azimuth[0]
    index = np.clip(np.searchsorted(azimuth, target) - 1, 0, len(psi) - 2)
    lo, hi = psi[index], psi[index + 1]

    def azimuth_of(angle):
        mx, my = radtan_distort(*k, r * np.cos(angle), r * np.sin(angle))
        return np.mod(np.arctan2(my, mx) - target + math.pi, 2 * math.pi) - math.pi

    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = azimuth_of(mid) < 0
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    mx, my = radtan_distort(*k, r * np.cos(lo), r * np.sin(lo))
    return mx * mx + my * my


# Mei: the unified projection onto the plane (x, y) / (z + xi d), then RadTan's distortion.
# Along a direction at angle t the plane's radius is sin t / (cos t + xi), increasing up to
# the unified limit cos t = -min(xi, 1 / xi); for xi > 1 the plane's image is the disk of
# radius 1 / sqrt(xi^2 - 1). The distortion's disk is RadTan's.


def mei_radius(xi: float, *k: float) -> float:
    """The radius of the disk on Mei's plane that the model uses: RadTan's (capped) and, for
    xi > 1, the unified projection's image."""
    r = min(radtan_r_max(*k), RADTAN_CAP)
    return min(r, 1 / math.sqrt((xi - 1) * (xi + 1))) if xi > 1 else r


def mei_half_angle(xi: float, *k: float) -> float:
    r = mei_radius(xi, *k)
    # the ray of the plane point at radius r: s (r, 1) - (0, xi) with
    # s = (xi + sqrt(1 + (1 - xi^2) r^2)) / (1 + r^2) (Mei's unprojection)
    s = (xi + math.sqrt(max(0.0, 1 + (1 - xi * xi) * r * r))) / (1 + r * r)
    return math.atan2(s * r, s - xi)


def mei_r2_max(xi: float, *k: float) -> float:
    return radtan_r2_max(*k, r=mei_radius(xi, *k))


def mei_r2_along(xi: float, *args) -> np.ndarray:
    *k, phi = args
    return radtan_r2_along(*k, phi, r=mei_radius(xi, *k))


# OpenCV's full model: rational radial, tangential, thin prism (the numpy formulas of OpenCV's
# documentation). Its domain is the disc where the lower bound of the smallest eigenvalue of
# the Jacobian's symmetric part, min(R, (r R)') - 6 |p| r - 2 r (|(s1, s3)| + 2 |(s2, s4)| r^2),
# stays positive (and the denominator of R too): found here by sign changes on a dense grid.


def opencv_distort(k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, x, y):
    s = x * x + y * y
    radial = (1 + k1 * s + k2 * s**2 + k3 * s**3) / (1 + k4 * s + k5 * s**2 + k6 * s**3)
    return (
        x * radial + 2 * p1 * x * y + p2 * (s + 2 * x * x) + s1 * s + s2 * s * s,
        y * radial + p1 * (s + 2 * y * y) + 2 * p2 * x * y + s3 * s + s4 * s * s,
    )


def _first_failure(g, cap=RADTAN_CAP) -> float:
    """The first r in (0, cap] where g(r) <= 0, by a dense grid and bisection (inf if none)."""
    r = np.concatenate(([0.0], np.geomspace(1e-4, cap, 200_001)))
    bad = np.nonzero(g(r) <= 0)[0]
    if not len(bad):
        return math.inf
    lo, hi = r[bad[0] - 1], r[bad[0]]
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) > 0 else (lo, mid)
    return hi


def opencv_r_max(k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4) -> float:
    def g(r):
        s = r * r
        numerator = 1 + k1 * s + k2 * s**2 + k3 * s**3
        denominator = 1 + k4 * s + k5 * s**2 + k6 * s**3
        with np.errstate(all="ignore"):
            radial = numerator / denominator
            d_numerator = k1 + 2 * k2 * s + 3 * k3 * s**2
            d_denominator = k4 + 2 * k5 * s + 3 * k6 * s**2
            d_radial = (d_numerator * denominator - numerator * d_denominator) / denominator**2
            lean = (
                r * (6 * math.hypot(p1, p2) + 2 * math.hypot(s1, s3))
                + 4 * math.hypot(s2, s4) * r**3
            )
            bound = np.minimum(radial, radial + 2 * s * d_radial) - lean
        return np.where(denominator > 0, bound, -1.0)

    return _first_failure(g)


def _boundary(distort, r, count=4096):
    """The image of the circle of radius r under distort: angles psi and azimuths."""
    psi = np.linspace(-math.pi, math.pi, count + 1)
    mx, my = distort(r * np.cos(psi), r * np.sin(psi))
    azimuth = np.unwrap(np.arctan2(my, mx))
    assert np.all(np.diff(azimuth) > 0) and abs(azimuth[-1] - azimuth[0] - 2 * math.pi) < 1e-9
    return psi, azimuth


def image_r2_max(distort, r) -> float:
    """The largest circle inside the image of the disc of radius r (inf for r >= the cap)."""
    if r >= RADTAN_CAP:
        return math.inf
    psi, _ = _boundary(distort, r)
    mx, my = distort(r * np.cos(psi), r * np.sin(psi))
    return float((mx * mx + my * my).min())


def image_r2_along(distort, r, phi) -> np.ndarray:
    """The squared radius of the image of the disc of radius r along each azimuth phi."""
    phi = np.asarray(phi, dtype=float)
    if r >= RADTAN_CAP:
        return np.full(phi.shape, math.inf)
    psi, azimuth = _boundary(distort, r)
    target = np.mod(phi - azimuth[0], 2 * math.pi) + azimuth[0]
    index = np.clip(np.searchsorted(azimuth, target) - 1, 0, len(psi) - 2)
    lo, hi = psi[index], psi[index + 1]

    def azimuth_of(angle):
        mx, my = distort(r * np.cos(angle), r * np.sin(angle))
        return np.mod(np.arctan2(my, mx) - target + math.pi, 2 * math.pi) - math.pi

    for _ in range(80):
        mid = 0.5 * (lo + hi)
        below = azimuth_of(mid) < 0
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    mx, my = distort(r * np.cos(lo), r * np.sin(lo))
    return mx * mx + my * my


def opencv_ends_before_a_pole(k) -> bool:
    """Whether the domain ends where the map stops being one-to-one, not at a pole of R (where
    the image runs off to infinity and a ring 1e-6 inside its edge is 1e17 px out, beyond what
    a round trip can resolve); the pole's edge has its own test in test_real_world_oracles."""
    r = opencv_r_max(*k)
    if not math.isfinite(r):
        return True
    s = r * r
    return 1 + k[5] * s + k[6] * s**2 + k[7] * s**3 > 0.1


def opencv_half_angle(*k) -> float:
    return math.atan(min(opencv_r_max(*k), RADTAN_CAP))


def _opencv_disc(*k) -> float:
    """The disc's radius; the cap where it ends at a pole of R (its image is then unbounded)."""
    r = opencv_r_max(*k)
    if not math.isfinite(r) or 1 + k[5] * r * r + k[6] * r**4 + k[7] * r**6 < 1e-6:
        return RADTAN_CAP
    return r


def opencv_r2_max(*k) -> float:
    return image_r2_max(lambda x, y: opencv_distort(*k, x, y), _opencv_disc(*k))


def opencv_r2_along(*args) -> np.ndarray:
    *k, phi = args
    return image_r2_along(lambda x, y: opencv_distort(*k, x, y), _opencv_disc(*k), phi)


# COLMAP's THIN_PRISM_FISHEYE: OpenCV's family (polynomial radial of degree 4 in s, tangential,
# the prism terms s1 = sx1, s3 = sy1) on the equidistant plane, whose radius is theta.


def tpf_distort(k1, k2, p1, p2, k3, k4, sx1, sy1, x, y):
    s = x * x + y * y
    radial = 1 + k1 * s + k2 * s**2 + k3 * s**3 + k4 * s**4
    return (
        x * radial + 2 * p1 * x * y + p2 * (s + 2 * x * x) + sx1 * s,
        y * radial + p1 * (s + 2 * y * y) + 2 * p2 * x * y + sy1 * s,
    )


def tpf_r_max(k1, k2, p1, p2, k3, k4, sx1, sy1) -> float:
    def g(r):
        s = r * r
        radial = 1 + k1 * s + k2 * s**2 + k3 * s**3 + k4 * s**4
        along = 1 + 3 * k1 * s + 5 * k2 * s**2 + 7 * k3 * s**3 + 9 * k4 * s**4
        lean = r * (6 * math.hypot(p1, p2) + 2 * math.hypot(sx1, sy1))
        return np.minimum(radial, along) - lean

    return min(_first_failure(g, math.pi), math.pi)


def tpf_half_angle(*k) -> float:
    return tpf_r_max(*k)


def tpf_r2_max(*k) -> float:
    return image_r2_max(lambda x, y: tpf_distort(*k, x, y), tpf_r_max(*k))


def tpf_r2_along(*args) -> np.ndarray:
    *k, phi = args
    return image_r2_along(lambda x, y: tpf_distort(*k, x, y), tpf_r_max(*k), phi)


# COLMAP's RAD_TAN_THIN_PRISM_FISHEYE (Project Aria's FisheyeRadTanThinPrism), from COLMAP's
# models.h: d(theta) = theta (1 + k0 theta^2 + ... + k5 theta^12), then the tangential (p0 on
# s + 2 x^2 in x, p1 on s + 2 y^2 in y) and prism terms of the radially distorted point.


def rttp_d(theta, *k):
    return theta * (1 + sum(c * theta ** (2 * i + 2) for i, c in enumerate(k)))


def rttp_fold(*k) -> float:
    """The first root of d'(theta) in (0, pi], or pi."""
    s = smallest_positive_root([1.0, *((2 * i + 3) * c for i, c in enumerate(k))], math.pi**2)
    return math.pi if s is None else math.sqrt(s)


def rttp_distort(p0, p1, s0, s1, s2, s3, x, y):
    s = x * x + y * y
    return (
        x + 2 * p1 * x * y + p0 * (s + 2 * x * x) + s0 * s + s1 * s * s,
        y + 2 * p0 * x * y + p1 * (s + 2 * y * y) + s2 * s + s3 * s * s,
    )


def rttp_tp_r_max(p0, p1, s0, s1, s2, s3) -> float:
    """Where the tangential and prism map stops being one-to-one by the bound on its
    Jacobian's symmetric part (the radial factor is 1 here)."""

    def g(r):
        return (
            1
            - r * (6 * math.hypot(p0, p1) + 2 * math.hypot(s0, s2))
            - 4 * math.hypot(s1, s3) * r**3
        )

    return _first_failure(g)


def rttp_top(*extra) -> tuple[float, float]:
    """(theta_max, the radius of the radially distorted disc the model covers)."""
    k, tp = extra[:6], extra[6:]
    theta_max = rttp_fold(*k)
    return theta_max, min(rttp_d(theta_max, *k), rttp_tp_r_max(*tp))


def rttp_half_angle(*extra) -> float:
    theta_max, top = rttp_top(*extra)
    k = extra[:6]
    if rttp_d(theta_max, *k) <= top:
        return theta_max
    lo, hi = 0.0, theta_max  # d grows on [0, theta_max]: bisect d = top
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rttp_d(mid, *k) < top else (lo, mid)
    return hi


def rttp_r2_max(*extra) -> float:
    return image_r2_max(lambda x, y: rttp_distort(*extra[6:], x, y), rttp_top(*extra)[1])


def rttp_r2_along(*args) -> np.ndarray:
    *extra, phi = args
    return image_r2_along(lambda x, y: rttp_distort(*extra[6:], x, y), rttp_top(*extra)[1], phi)


# Project Aria's left SLAM camera (projectaria_tools data/gen1/mps_sample/trajectory/
# online_calibration.jsonl, its first record; Aria's one focal length as fx and fy), 640 x 480:
# f, cx, cy, k0..k5, p0, p1, s0..s3 there. Aria puts the top-left pixel's centre at (0, 0), as
# unicam does (its image spans [-0.5, W - 0.5]).
ARIA_SLAM_LEFT = (
    241.74642944335938,
    241.74642944335938,
    320.6287536621094,
    242.64068603515625,
    -0.02694184333086,
    0.103186674416065,
    -0.072545729577541,
    0.01231786981225,
    0.001513113966211,
    -0.000479895825264,
    0.001933769090101,
    0.001900697243399,
    -0.003100696252658,
    -0.000324406602885,
    -0.002613446209579,
    1.6337084161e-05,
)
# and its RGB camera, 2880 x 2880 (the same record), whose d(theta) grows up to 180 degrees: its
# domain holds all of its image (the SLAM camera's d(theta) folds at 101 degrees, inside the
# corners of its 640 x 480 image, which are outside the lens' image circle)
ARIA_RGB = (
    1220.01943882295,
    1220.01943882295,
    1461.091249679011,
    1447.087207987354,
    0.411035882200732,
    -0.456468282322496,
    0.038303075146701,
    1.298336637403988,
    -1.770471163632234,
    0.654993502244781,
    -7.9203062637e-05,
    4.4207001233e-05,
    -0.000587384169463,
    0.00056439365081,
    0.000515794638327,
    0.000235027249453,
)
# the RGB camera as Aria records it in most sequences, 1408 x 1408: the calibration resized by
# s = 1408 / 2880 (f' = s f, c' = s (c + 0.5) - 0.5, as projectaria_tools rescales it)
_S = 1408 / 2880
ARIA_RGB_1408 = (
    *(_S * f for f in ARIA_RGB[:2]),
    *(_S * (c + 0.5) - 0.5 for c in ARIA_RGB[2:4]),
    *ARIA_RGB[4:],
)


def fov_r_max(w: float, eps: float = 2.0**-52) -> float:
    """FOV's unprojection radius: r_d = atan(2 tan(w / 2) r_u) / w at r_u = 1 / eps (where a
    ray stops being in front by a relative epsilon), below pi / (2 w)."""
    return min(math.pi / 2, math.atan(2 * math.tan(w / 2) / eps)) / w


@dataclass
class Spec:
    model: type
    extra: Callable[[], st.SearchStrategy]  # draws the model-specific parameters (tuple)
    half_angle: Callable[..., float]  # projection domain: theta < half_angle(*extra)
    r2_max: Callable[..., float]  # unprojection domain: r^2 < r2_max(*extra), unscaled
    euroc: tuple[float, ...]  # a reference calibration (EuRoC cam0, 752 x 480)
    # The unprojection domain's squared radius along each azimuth phi of the normalised image
    # plane, where it is not a circle (RadTan with tangential terms); r2_max is then the
    # largest circle inside it.
    r2_along: Callable[..., np.ndarray] | None = None

    @property
    def name(self) -> str:
        return self.model.name

    def r2_boundary(self, extra, phi: np.ndarray) -> np.ndarray:
        if self.r2_along is None:
            return np.full(np.shape(phi), self.r2_max(*extra))
        return self.r2_along(*extra, phi)

    def camera(self, linear, extra, dtype=F64):
        return self.model(*linear, *extra, dtype=dtype)


unit = st.floats(0.0, 1.0)


def edgy(low: float, high: float, edges) -> st.SearchStrategy:
    """Floats in [low, high] that hit the given edge values on purpose: a mixture of
    hypothesis' floats (which favour 0 and round numbers, and rarely land on or next to an end
    of the range, where the models change character), the edge values, and values spread
    evenly over the range. mutation/strategy_coverage.py counts what it reaches."""
    spread = st.integers(0, 2**52).map(lambda n: low + (high - low) * n / 2**52)
    return st.one_of(st.floats(low, high), st.sampled_from(edges[::-1]), spread)


# alpha: the pinhole (0), the widest UCM (0.5), either side of 0.5 (where the unprojection
# circle appears), and the edge of the range (1, where the domain shrinks to 90 degrees).
ALPHAS = edgy(0.0, 1.0, [0.0, 1e-9, 0.5 - 1e-9, 0.5, 0.5 + 1e-9, 0.999, 1.0 - 1e-9, 1.0])
# xi: the ends of the range put the DS projection centre on the sphere.
XIS = edgy(-1.0, 1.0, [-1.0, -1.0 + 1e-9, -0.999, 0.999, 1.0 - 1e-9, 1.0])
# beta: a flat ellipsoid and a long one.
BETAS = edgy(0.01, 10.0, [0.01, 0.0100001, 9.99999, 10.0])

# T265 cam0, Basalt's t265_kb4_calib.json (../shared/data/basalt/, from Basalt's data/ folder),
# 848 x 800: fx, fy, cx, cy, k1, k2, k3, k4.
T265_KB4 = (
    286.60144163375526,
    286.4617087423328,
    422.2765876951761,
    395.2246466040553,
    -0.006762412326815424,
    0.045170283325720005,
    -0.043515167278210636,
    0.008374959821591333,
)

SPECS = [
    Spec(
        Pinhole,
        lambda: st.just(()),
        lambda: math.pi / 2,
        lambda: math.inf,
        (458.654, 457.296, 367.215, 248.375),
    ),
    Spec(
        UCM,
        lambda: st.tuples(ALPHAS),
        ucm_half_angle,
        unified_r2_max,
        (460.0, 459.0, 365.9, 249.3, 0.65),
    ),
    Spec(
        EUCM,
        lambda: st.tuples(ALPHAS, BETAS),
        eucm_half_angle,
        unified_r2_max,
        (
            460.76484651566468,
            459.4051018049483,
            365.8937161309615,
            249.33499869752445,
            0.5903365915227143,
            1.127468196965374,
        ),
    ),
    Spec(
        DS,
        lambda: st.tuples(XIS, ALPHAS),
        ds_half_angle,
        lambda xi, alpha: unified_r2_max(alpha),
        (
            349.7560023050409,
            348.72454229977037,
            365.89440762590149,
            249.32995565708704,
            -0.2409573942178872,
            0.566996899163044,
        ),
    ),
    Spec(
        KB4,
        # Fisheye calibrations (T265, TUM-VI, Kalibr equidistant) have |k1| <~ 0.05 and
        # smaller higher terms; these ranges include lenses that fold well before 90 degrees.
        lambda: st.tuples(
            edgy(-0.1, 0.1, [0.0, -0.1, 0.1]),
            edgy(-0.05, 0.05, [0.0, -0.05, 0.05]),
            edgy(-0.05, 0.05, [0.0, -0.05, 0.05]),
            edgy(-0.01, 0.01, [0.0, -0.01, 0.01]),
        ),
        kb4_half_angle,
        kb4_r2_max,
        T265_KB4,
    ),
    Spec(
        RadTan,
        # Pinhole-radtan calibrations: EuRoC k1 = -0.28, k2 = 0.074, |p| ~ 2e-4; wide lenses
        # reach |k1| ~ 0.5 and |p| ~ 1e-3. These ranges include domains that end near 30 deg.
        lambda: st.tuples(
            edgy(-0.5, 0.5, [0.0, -0.5, 0.5]),
            edgy(-0.2, 0.2, [0.0, -0.2, 0.2]),
            edgy(-0.005, 0.005, [0.0, -0.005, 0.005]),
            edgy(-0.005, 0.005, [0.0, -0.005, 0.005]),
        ),
        radtan_half_angle,
        radtan_r2_max,
        # EuRoC's own sensor.yaml (design.md): pinhole-radtan cam0, 752 x 480
        (458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05),
        radtan_r2_along,
    ),
]
SPECS.append(
    Spec(
        Mei,
        # xi: RadTan (0), UCM's widest (1, where the plane is unbounded) and either side of it,
        # and the large xi of narrow calibrations (VINS-Fusion's EuRoC: 3.6); the coefficients
        # as RadTan's
        lambda: st.tuples(
            edgy(0.0, 4.0, [0.0, 1e-9, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 3.6313355285286337, 4.0]),
            edgy(-0.5, 0.5, [0.0, -0.5, 0.5]),
            edgy(-0.2, 0.2, [0.0, -0.2, 0.2]),
            edgy(-0.005, 0.005, [0.0, -0.005, 0.005]),
            edgy(-0.005, 0.005, [0.0, -0.005, 0.005]),
        ),
        mei_half_angle,
        mei_r2_max,
        # VINS-Fusion's config/euroc/cam0_mei.yaml (camodocal MEI), EuRoC cam0 752 x 480
        (
            2138.7619122017772,
            2131.5886210259278,
            361.19856633263799,
            248.27644773395667,
            3.6313355285286337,
            1.1757726639872075,
            15.491281051140213,
            -8.1237172954550494e-04,
            6.7297684030310243e-04,
        ),
        mei_r2_along,
    )
)
SPECS.append(
    Spec(
        OpenCV,
        # RadTan's ranges, and rational and thin prism terms of the size calibrations have (ROS
        # calib8.ini: k4 = 0.54, k5 = -0.028); the denominator may vanish inside the range
        lambda: st.tuples(
            edgy(-0.5, 0.5, [0.0, -0.5, 0.5]),
            edgy(-0.2, 0.2, [0.0, -0.2, 0.2]),
            edgy(-0.005, 0.005, [0.0, -0.005, 0.005]),
            edgy(-0.005, 0.005, [0.0, -0.005, 0.005]),
            edgy(-0.05, 0.05, [0.0, -0.05, 0.05]),
            edgy(-0.6, 0.6, [0.0, -0.6, 0.6]),
            edgy(-0.1, 0.1, [0.0, -0.1, 0.1]),
            edgy(-0.05, 0.05, [0.0, -0.05, 0.05]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
            edgy(-0.001, 0.001, [0.0, -0.001, 0.001]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
            edgy(-0.001, 0.001, [0.0, -0.001, 0.001]),
        ).filter(opencv_ends_before_a_pole),
        opencv_half_angle,
        opencv_r2_max,
        # EuRoC's sensor.yaml (radtan) with small rational and thin prism terms added, a
        # synthetic camera whose domain covers its 752 x 480 image (ROS's rational calib8.ini
        # folds inside its own bottom corners: the oracle tests use it)
        (
            458.654,
            457.296,
            367.215,
            248.375,
            -0.28340811,
            0.07395907,
            0.00019359,
            1.76187114e-05,
            0.01,
            0.05,
            0.01,
            0.001,
            2e-4,
            -1e-4,
            3e-4,
            1e-4,
        ),
        opencv_r2_along,
    )
)
SPECS.append(
    Spec(
        FOV,
        # w: the pinhole (0) and next to it (where the quotients switch to their series), SVO's
        # 0.932, and the end of the range (the image of the half-space shrinks to pi / (2 w))
        lambda: st.tuples(edgy(0.0, 3.0, [0.0, 1e-9, 1e-3, 0.932, 3.0])),
        lambda w: math.pi / 2,
        # unprojection: w r_d < pi / 2 and the ray in front by a relative epsilon (the
        # pinhole radius 1 / eps), which cuts first for tiny w
        lambda w: math.inf if w == 0 else fov_r_max(w) ** 2,
        # SVO's ATAN camera (rpg_svo svo_ros/param/camera_atan.yaml), 752 x 480
        (383.013152, 382.39248, 344.7056, 244.32688, 0.932),
    )
)
SPECS.append(
    Spec(
        ThinPrismFisheye,
        # KB4's ranges, and tangential and prism terms of the size of COLMAP's oracle camera
        lambda: st.tuples(
            edgy(-0.1, 0.1, [0.0, -0.1, 0.1]),
            edgy(-0.05, 0.05, [0.0, -0.05, 0.05]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
            edgy(-0.05, 0.05, [0.0, -0.05, 0.05]),
            edgy(-0.01, 0.01, [0.0, -0.01, 0.01]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
        ),
        tpf_half_angle,
        tpf_r2_max,
        # the T265's KB4 (Basalt) with COLMAP's oracle tangential and prism terms, 848 x 800
        (*T265_KB4[:6], 1e-4, -2e-4, *T265_KB4[6:], 3e-4, -1e-4),
        tpf_r2_along,
    )
)
SPECS.append(
    Spec(
        RadTanThinPrismFisheye,
        # KB4's ranges for k0..k3, the small k4, k5 of Aria's SLAM cameras, and tangential and
        # prism terms up to about twice theirs (|p|, |s| <~ 3e-3)
        lambda: st.tuples(
            edgy(-0.1, 0.1, [0.0, -0.1, 0.1]),
            edgy(-0.05, 0.12, [0.0, -0.05, 0.12]),
            edgy(-0.08, 0.05, [0.0, -0.08, 0.05]),
            edgy(-0.01, 0.015, [0.0, -0.01, 0.015]),
            edgy(-0.002, 0.002, [0.0, -0.002, 0.002]),
            edgy(-0.0005, 0.0005, [0.0, -0.0005, 0.0005]),
            *(edgy(-0.004, 0.004, [0.0, -0.004, 0.004]) for _ in range(6)),
        ),
        rttp_half_angle,
        rttp_r2_max,
        # the generic tests' reference window of 752 x 480 pixels lies in its image
        ARIA_RGB_1408,
        rttp_r2_along,
    )
)
SPEC_IDS = [spec.name for spec in SPECS]


def boundary_extras(spec: Spec) -> st.SearchStrategy:
    """The model-specific parameters with their edge values on purpose (``spec.extra()``)."""
    return spec.extra()


linear_params = st.tuples(
    st.floats(100.0, 1000.0),
    st.floats(100.0, 1000.0),
    st.floats(-50.0, 800.0),
    st.floats(-50.0, 600.0),
)


def directions(theta: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
    """Unit vectors at angle theta from the optical axis and azimuth phi."""
    s = torch.sin(theta)
    return torch.stack((s * torch.cos(phi), s * torch.sin(phi), torch.cos(theta)), -1)
