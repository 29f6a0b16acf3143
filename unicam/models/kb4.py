"""The Kannala-Brandt model (KB4): OpenCV fisheye, Kalibr pinhole-equi, Basalt kb4.

Its math only: the polynomial ``d(theta)``, its per-camera limits and its solver op's body; the
root finding, the cache and the Newton convention are ``unicam.solver``'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from ..base import CameraModel, FileForm
from ..fastpath import broadcast_shape
from ..numerics import epsilon, nonzero_sqrt, tiny
from ..solver import count_below, detached_root, first_root, newton_step, per_camera_op

_TABLE = 16  # angles per camera in the table that brackets each unprojection's root

# ------------------------------------------------------------------------------------------------
# the model's pieces


# The polynomial d(theta) = theta (1 + k1 theta^2 + k2 theta^4 + ...) takes any number of
# coefficients: KB4 has four, COLMAP's RAD_TAN_THIN_PRISM_FISHEYE six (its radial part).


def _poly(k: Sequence[Tensor], theta2: Tensor) -> Tensor:
    """``1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8 (+ ...)``, so that
    ``d = theta * poly``."""
    value = k[-1]
    for c in reversed(k[:-1]):
        value = c + theta2 * value
    return 1 + theta2 * value


def _slope(k: Sequence[Tensor], theta2: Tensor) -> Tensor:
    """``d'(theta) = 1 + 3 k1 theta^2 + 5 k2 theta^4 + 7 k3 theta^6 + 9 k4 theta^8 (+ ...)``."""
    value = (2 * len(k) + 1) * k[-1]
    for i in reversed(range(len(k) - 1)):
        value = (2 * i + 3) * k[i] + theta2 * value
    return 1 + theta2 * value


def _size(k: Sequence[Tensor], theta2: Tensor) -> Tensor:
    """``1 + |k1| theta^2 + ... + |k4| theta^8 (+ ...)``: the size of d's terms, for
    tolerances."""
    return _poly([c.abs() for c in k], theta2)


def _limits(k: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """``(theta_max, d(theta_max), fold)`` per camera from ``k = (..., [k1, k2, k3, k4, ...])``."""
    k = k.unbind(-1)
    lo = torch.zeros_like(k[0])
    # d' as a polynomial in s = theta^2, on s in [0, pi^2]
    slope = [1 + lo, *((2 * i + 3) * c for i, c in enumerate(k))]
    s_max, fold = first_root(slope, lo, lo + math.pi**2)
    theta_max = torch.where(fold, torch.sqrt(s_max), lo + math.pi)
    return theta_max, theta_max * _poly(k, theta_max * theta_max), fold


_limits_op = per_camera_op("kb4_limits", _limits, (None, None, torch.bool))


def limits(k: Sequence[Tensor]) -> tuple[Tensor, Tensor, Tensor]:
    """``(theta_max, d_max, fold)`` for the coefficient tensors ``k1..k4`` (or more: the
    coefficients of theta^3, theta^5, ...; detached).

    ``theta_max`` is the first positive root of ``d'`` in ``(0, pi]`` where there is one
    (``fold``), else ``pi``; ``d_max = d(theta_max)``.

    Example:
        >>> theta_max, d_max, fold = limits([torch.tensor(v) for v in (-0.1, 0.0, 0.0, 0.0)])
        >>> round(theta_max.item() ** 2, 6), fold.item()  # 1 - 0.3 theta^2 = 0
        (3.333333, True)
    """
    return _limits_op(torch.stack(torch.broadcast_tensors(*[c.detach() for c in k]), -1))


@torch.library.custom_op("unicam::kb4_solve", mutates_args=())
def _solve_op(
    k: Tensor, r: Tensor, theta_max: Tensor, d_max: Tensor, fold: Tensor, iterations: int
) -> Tensor:
    """Solve ``d(theta) = min(r, d_max)`` on ``[0, theta_max]``: the best of the iterates.

    A per-camera table of ``d`` at 16 angles brackets the root; interpolation starts Newton
    there, safeguarded: the bracket narrows with the sign of the residual, and a step that
    leaves it or does not move is replaced by bisection. At a fold (``d'`` vanishing at
    ``theta_max``) the root is nearly double and plain Newton only halves the error; there the
    step is scaled by ``2 sqrt(D) / (sqrt(D) + sqrt(T))`` with ``D = d_max - d(theta)`` and
    ``T = d_max - r``, which is Newton's method on ``sqrt(d_max - d)`` (linear at the fold) and
    the plain step close to the root; the last cell interpolates ``sqrt(d_max - d)`` too.
    """
    k = k.unbind(-1)
    t = torch.minimum(r, d_max)
    shape = broadcast_shape(t.shape, theta_max.shape)
    t = t.expand(shape)
    T = detached_root(d_max - t)
    # -- the bracket from the table
    cells = _TABLE
    grid = theta_max[..., None] * torch.linspace(
        0.0, 1.0, cells + 1, dtype=t.dtype, device=t.device
    )
    grid_d = grid * _poly([c[..., None] for c in k], grid * grid)
    cell = count_below(grid_d[..., 1:], t).clamp(max=cells - 1)
    grid, grid_d = grid.expand(*shape, cells + 1), grid_d.expand(*shape, cells + 1)
    lo, hi = grid.gather(-1, cell)[..., 0], grid.gather(-1, cell + 1)[..., 0]
    d_lo, d_hi = grid_d.gather(-1, cell)[..., 0], grid_d.gather(-1, cell + 1)[..., 0]
    top = fold & (cell[..., 0] == cells - 1)
    g_lo = detached_root(d_max - d_lo)
    rise = torch.where(top, g_lo - T, t - d_lo)
    gap = torch.where(top, g_lo, d_hi - d_lo)
    theta = lo + (hi - lo) * (rise / torch.where(gap > 0, gap, 1.0)).clamp(0, 1)
    # -- safeguarded Newton. A root stops changing once its residual is down to the rounding
    # of d (four ulps of the target, a sixteenth of what the caller accepts), so each one
    # depends on its own iterates only; the loop ends when all have, or the iterations run out.
    best, best_f = theta, torch.full_like(t, math.inf)
    enough = 4 * epsilon(t.dtype) * t
    active = torch.ones_like(t, dtype=torch.bool)
    for i in range(iterations + 1):
        theta2 = theta * theta
        f = theta * _poly(k, theta2) - t
        size = f.abs()
        better = (size < best_f) & active
        best, best_f = torch.where(better, theta, best), torch.where(better, size, best_f)
        active = best_f > enough
        if i == iterations or not bool(active.any()):
            break
        lo = torch.where(f < 0, theta, lo)
        hi = torch.where(f > 0, theta, hi)
        D = detached_root(d_max - t - f)
        numerator = torch.where(fold, 2 * D, 1.0)
        denominator = torch.where(fold, D + T, 1.0) * _slope(k, theta2)
        ok = denominator > 0
        candidate = theta - f * numerator / torch.where(ok, denominator, 1.0)
        ok = ok & (candidate >= lo) & (candidate <= hi) & (candidate != theta)
        theta = torch.where(ok, candidate, 0.5 * (lo + hi))
    return best


@_solve_op.register_fake
def _(k, r, theta_max, d_max, fold, iterations):
    return r.new_empty(torch.broadcast_shapes(r.shape, theta_max.shape))


def invert(k: Sequence[Tensor], r: Tensor, iterations: int) -> tuple[Tensor, Tensor]:
    """``theta`` in ``[0, theta_max]`` with ``d(theta) = r`` for the coefficients ``k``
    (``k1, k2, ...`` of any number) and the radii ``r >= 0``, and where it holds: ``r`` below
    ``d(theta_max)`` and the safeguarded Newton iterations converged. Differentiable in ``k``
    and ``r`` (the implicit function theorem's gradient, through one attached Newton step).

    Example:
        >>> k = [torch.tensor(v) for v in (-0.1, 0.0, 0.0, 0.0)]
        >>> theta, valid = invert(k, torch.tensor(0.9), 7)
        >>> round((theta * (1 - 0.1 * theta**2)).item(), 12), valid.item()
        (0.9, True)
    """
    theta_max, d_max, fold = limits(k)
    eps = epsilon(r.dtype)
    kd = [c.detach() for c in k]
    theta = _solve_op(
        torch.stack(torch.broadcast_tensors(*kd), -1),
        r.detach(),
        theta_max,
        d_max,
        fold,
        iterations,
    )
    # One Newton step with r and the coefficients attached: the value stays (it is the
    # root), the gradient is the implicit function theorem's, d theta = -d residual / d'.
    inside = r < d_max
    residual = theta * _poly(k, theta * theta) - torch.where(inside, r, d_max)
    slope = _slope(kd, theta * theta)
    error = residual.detach().abs()
    converged = (
        inside
        & (slope > math.sqrt(tiny(r.dtype)))
        & (error <= 32 * eps * (r.detach() + theta * _size(kd, theta * theta)))
        # and the root pins theta down to half the digits (not so near the fold that a
        # rounding error in d moves it far)
        & (error <= math.sqrt(eps) * slope * (1 + theta))
    )
    theta = newton_step(theta, residual, slope, converged)
    return theta, converged & (theta < theta_max)


def sphere_angle(x: Tensor, y: Tensor, z: Tensor) -> tuple[Tensor, ...]:
    """A point's direction on the unit sphere and its angle from the optical axis:
    ``(x, y, rho, theta, nonzero)``, with ``rho = sin(theta)`` the distance from the axis and
    ``nonzero`` false at the origin (whose direction is taken as the axis). The fisheye
    models' common first step (KB4 and COLMAP's thin-prism fisheyes)."""
    # On the unit sphere, after scaling by the largest component so that neither huge nor
    # tiny points over- or underflow: there rho = sin(theta), and rho = 0 is the axis.
    # The result does not depend on the scale (a point and its multiples project alike),
    # so the scale carries no gradient: it is computed detached, its reciprocal once.
    xd, yd, zd = x.detach(), y.detach(), z.detach()
    scale = torch.maximum(torch.maximum(xd.abs(), yd.abs()), zd.abs())
    nonzero = scale * scale > tiny(x.dtype)
    inverse = torch.where(nonzero, scale, 1.0).reciprocal_()
    x, y = x * inverse, y * inverse
    z = torch.where(nonzero, z * inverse, 1.0)  # the origin: any unit point
    inverse = torch.rsqrt(x * x + y * y + z * z)
    x, y, z = x * inverse, y * inverse, z * inverse
    rho, off_axis = nonzero_sqrt(x * x + y * y, tiny(x.dtype))
    theta = torch.atan2(torch.where(off_axis, rho, 0.0), z)
    return x, y, rho, theta, nonzero


def _theta_over_sin(theta: Tensor, sin: Tensor) -> Tensor:
    """``theta / sin(theta)``, by its series near 0 where the quotient's gradient is noise."""
    small = theta < 1e-3
    t2 = theta * theta
    series = 1 + t2 / 6 + 7 * t2 * t2 / 360
    return torch.where(small, series, theta / torch.where(small, 1.0, sin))


def _sin_over_theta(theta: Tensor) -> Tensor:
    """``sin(theta) / theta``, by its series near 0 where the quotient's gradient is noise."""
    small = theta.abs() < 1e-3
    t2 = theta * theta
    series = 1 - t2 / 6 + t2 * t2 / 120
    safe = torch.where(small, 1.0, theta)
    return torch.where(small, series, torch.sin(safe) / safe)


class KB4(CameraModel):
    """The Kannala-Brandt model with four coefficients, parameters ``[fx, fy, cx, cy, k1..k4]``.

    The angle ``theta = atan2(sqrt(x^2 + y^2), z)`` from the optical axis maps to the distorted
    radius ``d(theta) = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``, and
    ``u = fx d(theta) x / sqrt(x^2 + y^2) + cx`` (the principal point on the axis). This is
    OpenCV's ``cv2.fisheye``, Kalibr's ``pinhole-equi`` and Basalt's ``kb4``; ``atan2`` keeps
    it defined past 90 degrees. Zero coefficients are the equidistant fisheye ``d = theta``.

    Validity: ``theta < theta_max``, where ``theta_max`` is the first angle in ``(0, pi]`` at which
    the distorted radius stops growing (the first root of ``d'``), or ``pi`` if it grows all the
    way; the origin is invalid. Past ``theta_max`` two angles share a radius and the image
    folds back. Unprojection solves ``d(theta) = r`` (``r = |m|``) on ``[0, theta_max]`` by
    safeguarded Newton iterations and is valid for ``r < d(theta_max)`` where they converged;
    its gradients are the implicit function theorem's.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        k1: coefficient of theta^3 in d(theta), finite.
        k2: coefficient of theta^5, finite.
        k3: coefficient of theta^7, finite.
        k4: coefficient of theta^9, finite.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        The RealSense T265 (Basalt's calibration): a point in front, one 101 degrees off axis
        (``cv2.fisheye.projectPoints`` gives the first, it refuses points behind the camera),
        and the image corner, 113 degrees off axis.

        >>> from unicam import KB4
        >>> cam = KB4(286.6, 286.46, 422.28, 395.22, -0.00676, 0.04517, -0.04352, 0.00837)
        >>> pixels, valid = cam.project(torch.tensor([[0.5, -0.2, 1.0], [1.0, 0.0, -0.2]]))
        >>> pixels, valid
        (tensor([[553.7874, 342.6428],
                [873.3618, 395.2200]]), tensor([True, True]))
        >>> rays, valid = cam.unproject(torch.tensor([[0.0, 0.0]]))
        >>> valid.item(), round(torch.rad2deg(torch.acos(rays[0, 2])).item(), 1)
        (True, 113.4)
    """

    name = "kb4"
    param_names = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")
    files = (
        FileForm("basalt", ("kb4",)),
        FileForm(
            "kalibr", ("pinhole", "equidistant"), ("fx", "fy", "cx", "cy"), ("k1", "k2", "k3", "k4")
        ),
        FileForm(
            "euroc", ("pinhole", "equidistant"), ("fx", "fy", "cx", "cy"), ("k1", "k2", "k3", "k4")
        ),
        FileForm("colmap", ("OPENCV_FISHEYE",), ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")),
        FileForm(
            "colmap",
            ("RADIAL_FISHEYE",),
            ("f", "cx", "cy", "k1", "k2"),
            fixed={"k3": 0.0, "k4": 0.0},
        ),
        FileForm(
            "colmap",
            ("SIMPLE_RADIAL_FISHEYE",),
            ("f", "cx", "cy", "k1"),
            fixed={"k2": 0.0, "k3": 0.0, "k4": 0.0},
        ),
        # COLMAP's equidistant fisheye without distortion terms
        FileForm(
            "colmap",
            ("FISHEYE",),
            ("fx", "fy", "cx", "cy"),
            fixed=dict.fromkeys(("k1", "k2", "k3", "k4"), 0.0),
        ),
        FileForm(
            "colmap",
            ("SIMPLE_FISHEYE",),
            ("f", "cx", "cy"),
            fixed=dict.fromkeys(("k1", "k2", "k3", "k4"), 0.0),
        ),
        # camodocal's projection_parameters k2..k5, mu, mv, u0, v0 (its k2 is KB4's k1)
        FileForm(
            "camodocal", ("KANNALA_BRANDT",), ("k1", "k2", "k3", "k4", "fx", "fy", "cx", "cy")
        ),
        FileForm(
            "orbslam3", ("KannalaBrandt8",), ("fx", "fy", "cx", "cy"), ("k1", "k2", "k3", "k4")
        ),
        FileForm("ros", ("equidistant",), ("fx", "fy", "cx", "cy"), ("k1", "k2", "k3", "k4")),
        FileForm(
            "nerfstudio",
            ("OPENCV_FISHEYE",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "k3", "k4"),
        ),
    )
    _iterations = 7

    @classmethod
    def _project(cls, extra, x, y, z):
        theta_max, _, _ = limits(extra)
        x, y, rho, theta, nonzero = sphere_angle(x, y, z)
        # (x, y) d(theta) / rho = (x, y) (theta / sin theta) poly(theta^2)
        factor = _theta_over_sin(theta, rho) * _poly(extra, theta * theta)
        valid = nonzero & (theta < theta_max)
        return x * factor, y * factor, valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        r, nonzero = nonzero_sqrt(mx * mx + my * my, tiny(mx.dtype))
        r = torch.where(nonzero, r, torch.zeros_like(r))
        theta, valid = invert(extra, r, cls._iterations)
        # sin(theta) / r = sinc(theta) / poly(theta) on the solution: smooth through the centre
        poly = _poly(extra, theta * theta)
        factor = _sin_over_theta(theta) / torch.where(poly > 0, poly, torch.ones_like(poly))
        return mx * factor, my * factor, torch.cos(theta), valid
