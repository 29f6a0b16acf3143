"""What the generic tests need to know about each model, written independently of unicam's code.

For every model: a hypothesis strategy over its whole admissible parameter range (for the
polynomial models, over realistic coefficients), the half-angle of its projection domain and the
squared radius of its unprojection domain (in closed form, or with numpy for the polynomial
models: the oracles the masks are checked against), and a reference calibration (EuRoC cam0
from design.md; the T265 for KB4).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from hypothesis import strategies as st

from unicam import DS, EUCM, KB4, UCM, Pinhole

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
    radius = math.hypot(1.0, c)
    return min(math.pi, math.atan(c) + math.acos(max(-1.0, min(1.0, -xi / radius))))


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


@dataclass
class Spec:
    model: type
    extra: Callable[[], st.SearchStrategy]  # draws the model-specific parameters (tuple)
    half_angle: Callable[..., float]  # projection domain: theta < half_angle(*extra)
    r2_max: Callable[..., float]  # unprojection domain: r^2 < r2_max(*extra), unscaled
    euroc: tuple[float, ...]  # a reference calibration (EuRoC cam0, 752 x 480)

    @property
    def name(self) -> str:
        return self.model.name

    def camera(self, linear, extra, dtype=F64):
        return self.model(*linear, *extra, dtype=dtype)


unit = st.floats(0.0, 1.0)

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
        lambda: st.tuples(unit),
        ucm_half_angle,
        unified_r2_max,
        (460.0, 459.0, 365.9, 249.3, 0.65),
    ),
    Spec(
        EUCM,
        lambda: st.tuples(unit, st.floats(0.01, 10.0)),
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
        lambda: st.tuples(st.floats(-1.0, 1.0), unit),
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
            st.floats(-0.1, 0.1),
            st.floats(-0.05, 0.05),
            st.floats(-0.05, 0.05),
            st.floats(-0.01, 0.01),
        ),
        kb4_half_angle,
        kb4_r2_max,
        T265_KB4,
    ),
]
SPEC_IDS = [spec.name for spec in SPECS]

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
