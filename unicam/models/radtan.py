"""Radial-tangential (Brown-Conrady) distortion: OpenCV's default model, Kalibr's pinhole-radtan."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from ..base import CameraModel, FileForm, SpecialCase
from ..fastpath import broadcast_shape
from ..numerics import epsilon, tiny
from ..solver import (
    count_below,
    detached_root,
    newton_step,
    per_camera_op,
    polynomial_roots,
    polyval,
)


def _radius_cap(dtype: torch.dtype) -> float:
    """The largest normalised radius ``r = |(x, y)| / z`` in the domain: ``eps^-1/2``.

    Past it the quintic radial term leaves the float range (in float32) long before anything
    physical happens; it is 89.98 degrees off axis in float32, 90 - 9e-7 degrees in float64.
    """
    return epsilon(dtype) ** -0.5


def _distort(k: Sequence[Tensor], x: Tensor, y: Tensor, jacobian: bool = True):
    """``(mx, my)`` and the symmetric Jacobian ``(j11, j12, j22)`` of the distortion at (x, y)
    (only ``(mx, my)`` without ``jacobian``)."""
    k1, k2, p1, p2 = k
    xx, yy, xy = x * x, y * y, x * y
    s = xx + yy
    radial = 1 + s * (k1 + s * k2)
    mx = x * radial + 2 * p1 * xy + p2 * (s + 2 * xx)
    my = y * radial + p1 * (s + 2 * yy) + 2 * p2 * xy
    if not jacobian:
        return mx, my
    slope = k1 + 2 * k2 * s  # d radial / d s
    j11 = radial + 2 * xx * slope + 2 * p1 * y + 6 * p2 * x
    j12 = 2 * xy * slope + 2 * p1 * x + 2 * p2 * y
    j22 = radial + 2 * yy * slope + 6 * p1 * y + 2 * p2 * x
    return mx, my, j11, j12, j22


def _size(k: Sequence[Tensor], x: Tensor, y: Tensor) -> Tensor:
    """The size of the distortion's terms at (x, y), for tolerances."""
    k1, k2, p1, p2 = k
    s = x * x + y * y
    r = detached_root(s)
    return r * (1 + s * (k1.abs() + s * k2.abs())) + 3 * (p1.abs() + p2.abs()) * s


def _limits(k: Tensor) -> tuple[Tensor, Tensor]:
    """``(r_max, fold)`` per camera from ``k = (..., [k1, k2, p1, p2])``; see ``RadTan``."""
    k1, k2, p1, p2 = k.unbind(-1)
    a = 6 * torch.sqrt(p1 * p1 + p2 * p2)
    zero, one = torch.zeros_like(k1), torch.ones_like(k1)
    cap = _radius_cap(k.dtype)
    # g(r) = 1 - a r + b r^2 + c r^4 for (b, c) = (k1, k2) (the tangential eigenvalue radial)
    # and (3 k1, 5 k2) (the radial one, d(r radial)/dr): roots in r in [0, 1] and, as the
    # roots of w^4 g(1 / w) = c + b w^2 - a w^3 + w^4, in w = 1 / r in [1 / cap, 1].
    b = torch.stack((k1, 3 * k1, k1, 3 * k1), -1)
    c = torch.stack((k2, 5 * k2, k2, 5 * k2), -1)
    a, zero4, one4 = a[..., None].expand(b.shape), zero[..., None] + 0 * b, one[..., None] + 0 * b
    near = torch.tensor([True, True, False, False], device=k.device)
    coeffs = [
        torch.where(near, one4, c),
        torch.where(near, -a, zero4),
        b,
        torch.where(near, zero4, -a),
        torch.where(near, c, one4),
    ]
    lo = torch.where(near, zero4, one4 / cap)
    roots, found = polynomial_roots(coeffs, lo, one4)
    first = torch.where(found, roots, math.inf).amin(-1)  # the smallest r in [0, 1]
    last = torch.where(found, roots, -math.inf).amax(-1)  # the largest w: smallest r >= 1
    found = found.any(-1)
    near_root, far_root = first[..., :2], 1 / torch.where(found[..., 2:], last[..., 2:], 1.0)
    far_root = torch.where(found[..., 2:], far_root, math.inf)
    r_max = torch.where(found[..., :2], near_root, far_root).amin(-1)
    # without tangential terms the radial root is a fold: d(r radial)/dr = 0 there
    fold = (a[..., 0] == 0) & (r_max < cap)
    return r_max, fold


_limits_op = per_camera_op("radtan_limits", _limits, (None, torch.bool))


def limits(k: Sequence[Tensor]) -> tuple[Tensor, Tensor]:
    """``(r_max, fold)`` for the coefficient tensors ``k1, k2, p1, p2`` (detached).

    ``r_max`` is the radius (normalised, undistorted) of the disk on which the distortion is
    invertible by the criterion of ``RadTan``, ``inf`` where that holds everywhere; ``fold``
    where the radial profile itself turns there (no tangential terms).

    Example:
        >>> r_max, fold = limits([torch.tensor(v) for v in (-0.3, 0.0, 0.0, 0.0)])
        >>> round(r_max.item() ** 2, 6), fold.item()  # d(r (1 - 0.3 r^2)) / dr = 1 - 0.9 r^2
        (1.111111, True)
    """
    return _limits_op(torch.stack(torch.broadcast_tensors(*[c.detach() for c in k]), -1))


@torch.library.custom_op("unicam::radtan_solve", mutates_args=())
def _solve_op(
    k: Tensor, mx: Tensor, my: Tensor, r_top: Tensor, fold: Tensor, radial: int, planar: int
) -> tuple[Tensor, Tensor]:
    """Solve ``distort(x, y) = (mx, my)`` on ``|(x, y)| <= r_top``, detached.

    First the radial part along a direction e: m's direction turned back by the angle the
    tangential terms turn it, ``e . distort(r e) = e . m``. A per-camera grid of radii
    ``r_top 2^-j`` brackets the root within a factor of 2, interpolation starts and safeguarded
    Newton (at a fold Newton on ``sqrt(h_max - h)``, as in KB4) finishes it. Then Newton on
    the full 2D map from ``r e``, each step kept inside the disk.
    """
    k1, k2, p1, p2 = k.unbind(-1)
    eps = epsilon(mx.dtype)
    # Pixels beyond twice any distorted radius on the disk have no solution in it: solve a
    # shrunk copy instead (the caller's residual test rejects them), which keeps every
    # intermediate finite however far out the pixel is.
    s_top = r_top * r_top
    bound = (
        2 * r_top * (1 + s_top * (k1.abs() + s_top * k2.abs())) + 6 * (p1.abs() + p2.abs()) * s_top
    )
    t = detached_root(mx * mx + my * my)
    shrink = torch.where(t > bound, bound / torch.where(t > bound, t, 1.0), 1.0)
    mx, my = mx * shrink, my * shrink
    t = torch.minimum(t, bound)
    # -- radial. Along a unit direction e the distortion's radial component is
    # h(r) = e . distort(r e) = rho(r) + tau r^2 with rho(r) = r (1 + k1 r^2 + k2 r^4) and
    # tau = 3 (p1 e_y + p2 e_x); h increases on the whole disk (h' >= the eigenvalue bound) and
    # turns at its edge in the worst direction: a fold, handled as in KB4. Its perpendicular
    # component r^2 (p1 e_x - p2 e_y) turns m away from e, by up to 10 degrees at the edge.
    shape = broadcast_shape(t.shape, r_top.shape)
    t = t.expand(shape)
    unit_x = mx / torch.where(t > 0, t, 1.0)
    unit_y = my / torch.where(t > 0, t, 1.0)
    # a per-camera grid of radii r_top 2^-j (ascending) brackets the root of rho(r) = |m|
    levels = 32
    scale = [2.0 ** -(levels - 1 - i) for i in range(levels)]
    grid_r = r_top[..., None] * torch.tensor(scale, dtype=mx.dtype, device=mx.device)
    grid_rho = polyval([0, 1, 0, k1, 0, k2], grid_r, 1)
    count = count_below(grid_rho, t)
    grid_r = torch.cat((torch.zeros_like(grid_r[..., :1]), grid_r, grid_r[..., -1:]), -1)
    grid_r = grid_r.expand(*shape, levels + 2)
    lo, hi = grid_r.gather(-1, count)[..., 0], grid_r.gather(-1, count + 1)[..., 0]
    # turn e back by that angle, estimated at the radius interpolated in rho
    rho = [0, 1, 0, k1, 0, k2]
    rho_lo, rho_hi = polyval(rho, lo), polyval(rho, hi)
    gap = rho_hi - rho_lo
    r0 = lo + (hi - lo) * ((t - rho_lo) / torch.where(gap > 0, gap, 1.0)).clamp(0, 1)
    s0 = r0 * r0
    turn = r0 * (p1 * unit_x - p2 * unit_y) / torch.where(r0 > 0, 1 + s0 * (k1 + s0 * k2), 1.0)
    turn = torch.where(turn.abs() < 1, turn, 0.0)  # (tan of the angle) only where it is sane
    cos = torch.rsqrt(1 + turn * turn)
    sin = turn * cos
    unit_x, unit_y = cos * unit_x + sin * unit_y, cos * unit_y - sin * unit_x
    t = t * cos  # m's component along e
    tau = 3 * (p1 * unit_y + p2 * unit_x)
    h = [0, 1, tau, k1, 0, k2]
    # which brackets h's root too unless the tangential term moved it out of the cell
    h_max = polyval(h, r_top)
    target = torch.minimum(t, h_max)
    h_lo, h_hi = polyval(h, lo), polyval(h, hi)
    lo_ok, hi_ok = h_lo <= target, h_hi >= target
    lo, h_lo = torch.where(lo_ok, lo, 0.0), torch.where(lo_ok, h_lo, 0.0)
    hi, h_hi = torch.where(hi_ok, hi, r_top), torch.where(hi_ok, h_hi, h_max)
    # interpolate h in the bracket, or near an edge sqrt(h_max - h), linear at a fold
    edge = r_top < _radius_cap(mx.dtype)
    T = detached_root(h_max - target)
    g_lo, g_hi = detached_root(h_max - h_lo), detached_root(h_max - h_hi)
    rise = torch.where(edge, g_lo - T, target - h_lo)
    gap = torch.where(edge, g_lo - g_hi, h_hi - h_lo)
    r = lo + (hi - lo) * (rise / torch.where(gap > 0, gap, 1.0)).clamp(0, 1)
    for _ in range(radial):
        s = r * r
        f = polyval(h, r) - target
        lo = torch.where(f < 0, r, lo)
        hi = torch.where(f > 0, r, hi)
        D = detached_root(h_max - target - f)
        # Newton on sqrt(h_max - h) near an edge; the plain step where that has no slope
        fold_step = edge & (D > 0)
        slope = 1 + s * (3 * k1 + 5 * k2 * s) + 2 * tau * r
        numerator = torch.where(fold_step, 2 * D, 1.0)
        denominator = torch.where(fold_step, D + T, 1.0) * slope
        ok = denominator > 0
        candidate = r - f * numerator / torch.where(ok, denominator, 1.0)
        ok = ok & (candidate >= lo) & (candidate <= hi) & (candidate != r)
        done = f.abs() <= 8 * eps * (target + r * (1 + s * (k1.abs() + s * k2.abs())))
        if bool(done.all()):  # every r is frozen: further iterations change nothing
            break
        r = torch.where(done, r, torch.where(ok, candidate, 0.5 * (lo + hi)))
    # -- planar Newton from the radial solution along e
    x, y = r * unit_x, r * unit_y
    kk = (k1, k2, p1, p2)
    limit = r_top * r_top
    moving = torch.ones_like(x, dtype=torch.bool)
    for _ in range(planar):
        fx_, fy_, j11, j12, j22 = _distort(kk, x, y)
        ex, ey = fx_ - mx, fy_ - my
        det = j11 * j22 - j12 * j12
        ok = (det > 0) & (j11 > 0)
        det = torch.where(ok, det, torch.ones_like(det))
        dx = torch.where(ok, (j22 * ex - j12 * ey) / det, torch.zeros_like(det))
        dy = torch.where(ok, (j11 * ey - j12 * ex) / det, torch.zeros_like(det))
        # no step longer than the disk is wide (which also keeps absurd pixels finite), and a
        # step that leaves the disk goes half-way instead
        nx = x - dx.clamp(-2 * r_top, 2 * r_top)
        ny = y - dy.clamp(-2 * r_top, 2 * r_top)
        outside = nx * nx + ny * ny >= limit
        nx = torch.where(outside, 0.5 * (x + nx), nx)
        ny = torch.where(outside, 0.5 * (y + ny), ny)
        # A point stops once its step is down to the rounding of the residual (a few ulps of
        # x and y), so each depends on its own iterates only; the loop ends when all have.
        x, y = torch.where(moving, nx, x), torch.where(moving, ny, y)
        moving &= torch.maximum(dx.abs(), dy.abs()) > 4 * eps * (x.abs() + y.abs())
        if not bool(moving.any()):
            break
    # keep what failed to converge bounded: onto the disk's edge
    s = x * x + y * y
    shrink = torch.where(s > limit, r_top / detached_root(torch.where(s > limit, s, limit)), 1.0)
    return x * shrink, y * shrink


@_solve_op.register_fake
def _(k, mx, my, r_top, fold, radial, planar):
    shape = torch.broadcast_shapes(mx.shape, r_top.shape)
    return mx.new_empty(shape), mx.new_empty(shape)


class RadTan(CameraModel):
    """The pinhole camera with radial-tangential distortion, ``[fx, fy, cx, cy, k1, k2, p1, p2]``.

    The pinhole point ``(x', y') = (x, y) / z``, ``s = x'^2 + y'^2``, is distorted to
    ``mx = x' (1 + k1 s + k2 s^2) + 2 p1 x' y' + p2 (s + 2 x'^2)``,
    ``my = y' (1 + k1 s + k2 s^2) + p1 (s + 2 y'^2) + 2 p2 x' y'``, and
    ``u = fx mx + cx``. This is OpenCV's default model with ``D = [k1, k2, p1, p2]``, Kalibr's
    ``pinhole-radtan`` (``[k1, k2, r1, r2]``) and the model of EuRoC's ``sensor.yaml``.

    Validity: ``z`` above a relative epsilon of ``|P|`` (as for ``Pinhole``) and
    ``sqrt(s) < r_max``: the disk on which the distortion is invertible. The map is the
    gradient of ``(s + k1 s^2 / 2 + k2 s^3 / 3) / 2 + (p1 y' + p2 x') s``, so its Jacobian is
    symmetric, and where the Jacobian is positive definite on a disk the map is one-to-one
    there. Its eigenvalues are at least ``min(1 + k1 s + k2 s^2, 1 + 3 k1 s + 5 k2 s^2) -
    6 |(p1, p2)| sqrt(s)`` (the radial profile's two eigenvalues less the tangential part's
    spectral norm), so ``r_max`` is the first radius at which that bound reaches zero: exactly
    where the radial profile ``r (1 + k1 r^2 + k2 r^4)`` turns when ``p1 = p2 = 0``, within
    ``O(p^2)`` of the exact limit otherwise. ``r_max`` is ``inf`` (the whole half-space, up to
    ``eps^-1/2`` where the quintic term would overflow float32) when the bound stays positive,
    as for EuRoC's calibration. Unprojection solves the 2D distortion by Newton iterations
    and is valid where they converged to a point inside the disk; the unprojection domain is
    the disk's image, a circle only without tangential terms.

    Args:
        fx: focal length in x, in pixels, > 0.
        fy: focal length in y, in pixels, > 0.
        cx: principal point x in pixels.
        cy: principal point y in pixels.
        k1: radial coefficient of s, finite.
        k2: radial coefficient of s^2, finite.
        p1: tangential coefficient, finite.
        p2: tangential coefficient, finite.
        size: optional image size ``(width, height)``.
        dtype: of the parameter tensor (see ``Pinhole``).
        device: of the parameter tensor (see ``Pinhole``).

    Example:
        EuRoC's cam0 (its ``sensor.yaml``), as ``cv2.projectPoints`` and ``cv2.undistortPoints``
        (iterated to convergence) give it: a point, and the ray of the top-left pixel.

        >>> from unicam import RadTan
        >>> cam = RadTan(458.654, 457.296, 367.215, 248.375,
        ...              -0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, size=(752, 480))
        >>> cam.project(torch.tensor([0.4, -0.3, 1.0]))
        (tensor([538.5093, 120.3083]), tensor(True))
        >>> rays, valid = cam.unproject(torch.tensor([0.0, 0.0]))
        >>> rays[:2] / rays[2], valid  # x / z, y / z
        (tensor([-1.0967, -0.7445]), tensor(True))
    """

    name = "radtan"
    param_names = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
    # mirroring x (x' -> -x') maps the model onto itself with p2 -> -p2; mirroring y, p1 -> -p1
    odd_under_flip = {"x": ("p2",), "y": ("p1",)}
    files = (
        FileForm(
            "kalibr", ("pinhole", "radtan"), ("fx", "fy", "cx", "cy"), ("k1", "k2", "p1", "p2")
        ),
        FileForm(
            "euroc",
            ("pinhole", "radial-tangential"),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2"),
        ),
        FileForm("colmap", ("OPENCV",), ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")),
        FileForm(
            "colmap", ("RADIAL",), ("f", "cx", "cy", "k1", "k2"), fixed={"p1": 0.0, "p2": 0.0}
        ),
        FileForm(
            "colmap",
            ("SIMPLE_RADIAL",),
            ("f", "cx", "cy", "k1"),
            fixed={"k2": 0.0, "p1": 0.0, "p2": 0.0},
        ),
        FileForm("camodocal", ("PINHOLE",), ("k1", "k2", "p1", "p2", "fx", "fy", "cx", "cy")),
        # OpenCV's five coefficients: RadTan where k3 is zero (the OpenCV model otherwise)
        FileForm(
            "orbslam3",
            ("PinHole",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed={"k3": 0.0},
        ),
        FileForm(
            "ros",
            ("plumb_bob",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed={"k3": 0.0},
        ),
        FileForm(
            "nerfstudio",
            ("OPENCV",),
            ("fx", "fy", "cx", "cy"),
            ("k1", "k2", "p1", "p2", "k3"),
            fixed={"k3": 0.0},
        ),
    )
    special_cases = (SpecialCase("pinhole", {"k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0}),)
    _radial_iterations = 10
    _planar_iterations = 10

    @classmethod
    def _project(cls, extra, x, y, z):
        r_max, _ = limits(extra)
        limit = torch.minimum(r_max, torch.full_like(r_max, _radius_cap(x.dtype)))
        # the masks on detached values: they need no autograd graph
        xd, yd, zd = x.detach(), y.detach(), z.detach()
        d2 = xd * xd + yd * yd + zd * zd
        forward = (d2 > tiny(x.dtype)) & (zd > 0) & (zd * zd > epsilon(x.dtype) ** 2 * d2)
        z_safe = torch.where(forward, z, 1.0)  # one where for both quotients (safe_divide's)
        xp, yp = x / z_safe, y / z_safe
        xpd, ypd = xp.detach(), yp.detach()
        inside = xpd * xpd + ypd * ypd < limit * limit
        valid = forward & inside
        # outside the disk the polynomial may overflow: distort a harmless point instead
        xp, yp = torch.where(inside, xp, 0.0), torch.where(inside, yp, 0.0)
        mx, my = _distort(extra, xp, yp, jacobian=False)
        return mx, my, valid

    @classmethod
    def _unproject(cls, extra, mx, my):
        x, y, converged = undistort(extra, mx, my)
        inverse_norm = torch.rsqrt(x * x + y * y + 1)
        return x * inverse_norm, y * inverse_norm, inverse_norm, converged


def undistort(
    k: Sequence[Tensor], mx: Tensor, my: Tensor, r_limit: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor]:
    """The undistorted point ``(x, y)`` with ``distort(x, y) = (mx, my)`` on the disk of
    ``RadTan``'s domain, and where it converged (the unprojection's mask).

    ``k`` are the coefficient tensors ``k1, k2, p1, p2`` (attached: the result carries the
    implicit function theorem's gradient in them and in ``m``). ``r_limit`` (detached, per
    camera) shrinks the disk further, for a model that composes the distortion with a
    projection whose image is a smaller disk (Mei's, for xi > 1).

    Example:
        >>> k = [torch.tensor(v) for v in (-0.3, 0.0, 0.0, 0.0)]
        >>> x, y, ok = undistort(k, torch.tensor(0.35), torch.tensor(0.0))
        >>> round(x.item() * (1 - 0.3 * x.item() ** 2), 12), ok.item()  # distort(x) = 0.35
        (0.35, True)
    """
    r_max, fold = limits(k)
    eps = epsilon(mx.dtype)
    r_top = torch.minimum(r_max, torch.full_like(r_max, _radius_cap(mx.dtype)))
    if r_limit is not None:
        fold = fold & (r_max <= r_limit)
        r_top = torch.minimum(r_top, r_limit)
    kd = [c.detach() for c in k]
    x, y = _solve_op(
        torch.stack(torch.broadcast_tensors(*kd), -1),
        mx.detach(),
        my.detach(),
        r_top,
        fold,
        RadTan._radial_iterations,
        RadTan._planar_iterations,
    )
    # One Newton step with m and the coefficients attached: the value stays (it is the
    # root), the gradient is the implicit function theorem's, d x = -J^-1 d residual.
    fx_, fy_, j11, j12, j22 = _distort(k, x, y)
    j11, j12, j22 = j11.detach(), j12.detach(), j22.detach()
    ex, ey = fx_ - mx, fy_ - my
    det = j11 * j22 - j12 * j12
    regular = (det > math.sqrt(tiny(mx.dtype))) & (j11 > 0)
    det = torch.where(regular, det, 1.0)
    dx = (j22 * ex - j12 * ey) / det
    dy = (j11 * ey - j12 * ex) / det
    error = detached_root(ex.detach() ** 2 + ey.detach() ** 2)
    t = detached_root(mx.detach() ** 2 + my.detach() ** 2)
    s = x * x + y * y
    converged = (
        regular
        & (t < math.inf)  # |m| overflowed: no tolerance to test against
        & (error <= 32 * eps * (t + _size(kd, x, y)))
        & (s < r_top * r_top)
        # and the root pins (x, y) down to half the digits: near the disk's edge, where the
        # Jacobian is close to singular, a rounding error in m can move it far
        & (dx.detach() ** 2 + dy.detach() ** 2 <= eps * (1 + s))
    )
    x = newton_step(x, dx, 1.0, converged)
    y = newton_step(y, dy, 1.0, converged)
    return x, y, converged
