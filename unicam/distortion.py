"""The distortions of a normalised plane that OpenCV's and COLMAP's models share, and the one
iterative undistortion they all use.

A model that is a projection followed by a distortion of its plane (OpenCV's full model on the
pinhole plane, COLMAP's fisheye models on the equidistant plane) builds its distortion here as
coefficients of one family, the Brown-Conrady family with OpenCV's rational radial term and
thin prism:

    s = x^2 + y^2,   R(s) = N(s) / D(s),   N = 1 + n1 s + ... + n6 s^6,  D = 1 + d1 s + d2 s^2 + d3 s^3
    mx = x R + 2 p1 x y + p2 (s + 2 x^2) + s1 s + s2 s^2
    my = y R + p1 (s + 2 y^2) + 2 p2 x y + s3 s + s4 s^2

``coefficients`` lays a model's parameters out in that family, ``distort`` evaluates it with
its Jacobian, ``limit`` gives the disc on which it is one-to-one and ``undistort`` inverts it
there (detached iterations in one custom op, then one attached Newton step for the gradient:
``unicam.solver``'s convention).

The disc. The symmetric part of the Jacobian has its smallest eigenvalue at least
``min(R, R + 2 s R') - 6 |(p1, p2)| r - 2 r (|(s1, s3)| + 2 |(s2, s4)| s)``: the radial map's
eigenvalues are ``R`` (across) and ``(r R)' = R + 2 s R'`` (along the radius), the tangential
terms' Jacobian is symmetric with norm at most ``6 |p| r`` and the thin prism's is the outer
product ``(s1 + 2 s2 s, s3 + 2 s4 s) (2 x, 2 y)``. Where that bound is positive on a disc (a
convex set) the map is one-to-one there and its Jacobian invertible: ``r_max`` is its first
root, or the first root of ``D`` (``limit``: the first sign change on a grid of 64 radii per
octave, refined by bisection). Without tangential and prism terms it is the first fold of the radial profile
``r R(r^2)``; it is RadTan's criterion for RadTan's coefficients.

Example:
    >>> import torch
    >>> k = coefficients(torch.tensor(-0.3), numerator=(torch.tensor(-0.3),))
    >>> r_max = limit(k)
    >>> round(r_max.item() ** 2, 6)  # d(r (1 - 0.3 r^2)) / dr = 1 - 0.9 r^2
    1.111111
    >>> x, y, ok = undistort(k, torch.tensor(0.35), torch.tensor(0.0), r_max)
    >>> round(x.item() * (1 - 0.3 * x.item() ** 2), 12), ok.item()
    (0.35, True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from .fastpath import broadcast_shape
from .numerics import epsilon, tiny
from .solver import count_below, detached_root, newton_step, per_camera_op

__all__ = ["COUNT", "coefficients", "distort", "limit", "undistort"]

NUMERATOR = 6
DENOMINATOR = 3
COUNT = NUMERATOR + DENOMINATOR + 2 + 4
"""The number of coefficients of the family: ``n1..n6, d1..d3, p1, p2, s1..s4``."""


def coefficients(
    like: Tensor,
    numerator: Sequence[Tensor] = (),
    denominator: Sequence[Tensor] = (),
    tangential: Sequence[Tensor] = (),
    prism: Sequence[Tensor] = (),
) -> list[Tensor]:
    """The family's ``COUNT`` coefficients, the missing ones zero (shaped as ``like``):
    ``numerator`` ``n1, n2, ...``, ``denominator`` ``d1, ...``, ``tangential`` ``(p1, p2)``,
    ``prism`` ``(s1, s2, s3, s4)``.

    Example:
        >>> k = coefficients(torch.tensor(0.0), tangential=(torch.tensor(1e-3), torch.tensor(0.0)))
        >>> len(k), k[NUMERATOR + DENOMINATOR].item()
        (15, 0.001)
    """
    zero = torch.zeros_like(like)

    def padded(values, count):
        values = list(values)
        return values + [zero] * (count - len(values))

    return [
        *padded(numerator, NUMERATOR),
        *padded(denominator, DENOMINATOR),
        *padded(tangential, 2),
        *padded(prism, 4),
    ]


def _split(k: Sequence[Tensor]):
    n = k[:NUMERATOR]
    d = k[NUMERATOR : NUMERATOR + DENOMINATOR]
    p1, p2, s1, s2, s3, s4 = k[NUMERATOR + DENOMINATOR :]
    return n, d, p1, p2, s1, s2, s3, s4


def _horner(c: Sequence[Tensor], s: Tensor) -> tuple[Tensor, Tensor]:
    """``1 + c1 s + c2 s^2 + ...`` and its derivative in ``s``."""
    value = torch.zeros_like(s)
    slope = torch.zeros_like(s)
    for c_i in reversed(c):
        slope = slope * s + value
        value = value * s + c_i
    # value is c1 + c2 s + ...: the polynomial is 1 + s value, its derivative value + s slope
    return 1 + s * value, value + s * slope


def distort(k: Sequence[Tensor], x: Tensor, y: Tensor, jacobian: bool = True):
    """``(mx, my)`` of the family at ``(x, y)`` and its Jacobian ``(j11, j12, j21, j22)``
    (``j12 = d mx / d y``; only ``(mx, my)`` without ``jacobian``).

    Example:
        >>> k = coefficients(torch.tensor(0.0), numerator=(torch.tensor(0.1),))
        >>> distort(k, torch.tensor(1.0), torch.tensor(0.0), jacobian=False)  # 1 + 0.1
        (tensor(1.1000), tensor(0.))
    """
    n, d, p1, p2, s1, s2, s3, s4 = _split(k)
    xx, yy, xy = x * x, y * y, x * y
    s = xx + yy
    numerator, numerator_slope = _horner(n, s)
    denominator, denominator_slope = _horner(d, s)
    # D > 0 on the disc; elsewhere a harmless 1 (the caller masks)
    denominator = torch.where(denominator > 0, denominator, 1.0)
    radial = numerator / denominator
    prism_x = s1 + s2 * s
    prism_y = s3 + s4 * s
    mx = x * radial + 2 * p1 * xy + p2 * (s + 2 * xx) + s * prism_x
    my = y * radial + p1 * (s + 2 * yy) + 2 * p2 * xy + s * prism_y
    if not jacobian:
        return mx, my
    slope = (numerator_slope - radial * denominator_slope) / denominator  # d R / d s
    gx = 2 * (s1 + 2 * s2 * s)  # d (s prism_x) / d s, doubled: d / dx = x gx
    gy = 2 * (s3 + 2 * s4 * s)
    j11 = radial + 2 * xx * slope + 2 * p1 * y + 6 * p2 * x + x * gx
    j12 = 2 * xy * slope + 2 * p1 * x + 2 * p2 * y + y * gx
    j21 = 2 * xy * slope + 2 * p1 * x + 2 * p2 * y + x * gy
    j22 = radial + 2 * yy * slope + 6 * p1 * y + 2 * p2 * x + y * gy
    return mx, my, j11, j12, j21, j22


def _size(k: Sequence[Tensor], x: Tensor, y: Tensor) -> Tensor:
    """The size of the distortion's terms at (x, y), for tolerances."""
    n, d, p1, p2, s1, s2, s3, s4 = _split(k)
    s = x * x + y * y
    numerator, _ = _horner([c.abs() for c in n], s)
    denominator, _ = _horner(d, s)
    denominator = torch.where(denominator > 0, denominator, 1.0)
    denominator_size, _ = _horner([c.abs() for c in d], s)
    r = detached_root(s)
    radial = numerator * denominator_size / (denominator * denominator)
    prism = (s1.abs() + s3.abs()) + (s2.abs() + s4.abs()) * s
    return r * radial + 3 * (p1.abs() + p2.abs()) * s + s * prism


def radius_cap(dtype: torch.dtype) -> float:
    """The largest radius any disc reaches, ``eps^-1/2``: past it the polynomials leave the
    float range (as ``RadTan``'s)."""
    return epsilon(dtype) ** -0.5


_GRID = 64  # samples per octave of r in the search for r_max
_LOWEST = -20  # the grid starts at r = 2^-20 (the bound is 1 - O(r) below it)


def _bound(k: Sequence[Tensor], r: Tensor) -> Tensor:
    """The eigenvalue bound of the module docstring at radius ``r``, or ``-1`` where the
    rational factor's denominator is not positive."""
    n, d, p1, p2, s1, s2, s3, s4 = _split(k)
    s = r * r
    numerator, numerator_slope = _horner(n, s)
    denominator, denominator_slope = _horner(d, s)
    positive = denominator > 0
    denominator = torch.where(positive, denominator, 1.0)
    radial = numerator / denominator
    along = radial + 2 * s * (numerator_slope - radial * denominator_slope) / denominator
    lean = r * (
        6 * torch.sqrt(p1 * p1 + p2 * p2)
        + 2 * torch.sqrt(s1 * s1 + s3 * s3)
        + 4 * torch.sqrt(s2 * s2 + s4 * s4) * s
    )
    return torch.where(positive, torch.minimum(radial, along) - lean, -1.0)


def _limit(k: Tensor) -> tuple[Tensor]:
    """``r_max`` per camera from the stacked coefficients ``(..., COUNT)``: the first sign
    change of ``_bound`` on a grid of 64 radii per octave from ``2^-20`` to ``radius_cap``,
    refined by bisection to the dtype's precision (``radius_cap`` where there is none)."""
    cap = radius_cap(k.dtype)
    top = math.log2(cap)
    steps = int((top - _LOWEST) * _GRID) + 1
    exponents = torch.linspace(_LOWEST, top, steps, dtype=k.dtype, device=k.device)
    grid = torch.exp2(exponents)
    columns = [c[..., None] for c in k.unbind(-1)]
    bad = _bound(columns, grid) <= 0
    found = bad.any(-1)
    first = torch.where(found, bad.int().argmax(-1), steps - 1)
    hi = grid[first]
    lo = torch.where(first > 0, grid[(first - 1).clamp(min=0)], 0.0)
    plain = list(k.unbind(-1))
    for _ in range(60 if k.dtype == torch.float64 else 30):
        mid = 0.5 * (lo + hi)
        inside = _bound(plain, mid) > 0
        lo, hi = torch.where(inside, mid, lo), torch.where(inside, hi, mid)
    return (torch.where(found, lo, torch.full_like(lo, cap)),)


_limit_op = per_camera_op("distortion_limit", _limit, (None,))


def limit(k: Sequence[Tensor]) -> Tensor:
    """``r_max`` (detached, per camera): the radius of the disc on which the distortion with
    coefficients ``k`` (``coefficients``'s layout) is one-to-one, capped at
    ``radius_cap``. See the module docstring for the criterion."""
    stacked = torch.stack(torch.broadcast_tensors(*[c.detach() for c in k]), -1)
    return _limit_op(stacked)[0]


def _radial_profile(k: Sequence[Tensor], r: Tensor) -> tuple[Tensor, Tensor]:
    """``r R(r^2)`` and its derivative in ``r``, ``R + 2 s R'``; infinite at and past a pole
    (the denominator's first root), where the profile runs off."""
    n, d = k[:NUMERATOR], k[NUMERATOR : NUMERATOR + DENOMINATOR]
    s = r * r
    numerator, numerator_slope = _horner(n, s)
    denominator, denominator_slope = _horner(d, s)
    positive = denominator > 0
    denominator = torch.where(positive, denominator, 1.0)
    radial = numerator / denominator
    slope = (numerator_slope - radial * denominator_slope) / denominator
    rho, rho_slope = r * radial, radial + 2 * s * slope
    return torch.where(positive, rho, math.inf), torch.where(positive, rho_slope, math.inf)


@torch.library.custom_op("unicam::undistort", mutates_args=())
def _undistort_op(
    k: Tensor, mx: Tensor, my: Tensor, r_top: Tensor, iterations: int
) -> tuple[Tensor, Tensor]:
    """Solve ``distort(x, y) = (mx, my)`` on ``|(x, y)| <= r_top``, detached.

    A start on the radial profile along m's direction (``r R(r^2) = |m|``: a per-camera grid
    of radii ``r_top 2^-j`` brackets it, safeguarded Newton finishes it; the profile grows on
    the disc), then Newton on the 2D map with its full Jacobian, each step kept inside the disc
    and cut to a quarter where it does not reduce the residual (on the disc the Newton
    direction always descends: the Jacobian's symmetric part is positive definite there).
    """
    coeffs = list(k.unbind(-1))
    eps = epsilon(mx.dtype)
    kb = [c[..., None] for c in coeffs]
    # Pixels far beyond anything the disc reaches have no solution: solve a shrunk copy
    # (the caller's residual test rejects them), which keeps every intermediate finite.
    edge, _ = _radial_profile(coeffs, r_top)  # infinite at a pole: nothing to shrink
    bound = 2 * edge.abs() + 2 * r_top * _size(coeffs, r_top, torch.zeros_like(r_top))
    t = detached_root(mx * mx + my * my)
    shrink = torch.where(t > bound, bound / torch.where(t > bound, t, 1.0), 1.0)
    mx, my = mx * shrink, my * shrink
    t = torch.minimum(t, bound)
    shape = broadcast_shape(t.shape, r_top.shape)
    t = t.expand(shape)
    unit_x = mx / torch.where(t > 0, t, 1.0)
    unit_y = my / torch.where(t > 0, t, 1.0)
    # -- radial start: bracket r R(r^2) = t on the grid r_top 2^-j, then safeguarded Newton
    levels = 32
    scale = [2.0 ** -(levels - 1 - i) for i in range(levels)]
    grid_r = r_top[..., None] * torch.tensor(scale, dtype=mx.dtype, device=mx.device)
    grid_rho, _ = _radial_profile(kb, grid_r)
    below = count_below(grid_rho, t)
    grid_r = torch.cat((torch.zeros_like(grid_r[..., :1]), grid_r, grid_r[..., -1:]), -1)
    grid_r = grid_r.expand(*shape, levels + 2)
    lo, hi = grid_r.gather(-1, below)[..., 0], grid_r.gather(-1, below + 1)[..., 0]
    rho_lo, _ = _radial_profile(coeffs, lo)
    rho_hi, _ = _radial_profile(coeffs, hi)
    gap = rho_hi - rho_lo
    r = lo + (hi - lo) * ((t - rho_lo) / torch.where(gap > 0, gap, 1.0)).clamp(0, 1)
    for _ in range(iterations):
        rho, slope = _radial_profile(coeffs, r)
        f = rho - t
        lo = torch.where(f < 0, r, lo)
        hi = torch.where(f > 0, r, hi)
        ok = slope > 0
        candidate = r - f / torch.where(ok, slope, 1.0)
        ok = ok & (candidate >= lo) & (candidate <= hi)
        if bool((f.abs() <= 4 * eps * t).all()):
            break
        r = torch.where(ok, candidate, 0.5 * (lo + hi))
    # -- planar Newton from there
    x, y = r * unit_x, r * unit_y
    limit_sq = r_top * r_top
    mxe, mye, j11, j12, j21, j22 = distort(coeffs, x, y)
    ex, ey = mxe - mx, mye - my
    error = ex * ex + ey * ey
    moving = torch.ones_like(x, dtype=torch.bool)
    for _ in range(iterations):
        det = j11 * j22 - j12 * j21
        ok = det.abs() > 0
        det = torch.where(ok, det, 1.0)
        dx = torch.where(ok, (j22 * ex - j12 * ey) / det, 0.0)
        dy = torch.where(ok, (j11 * ey - j21 * ex) / det, 0.0)
        dx, dy = dx.clamp(-2 * r_top, 2 * r_top), dy.clamp(-2 * r_top, 2 * r_top)
        nx, ny = x - dx, y - dy
        outside = nx * nx + ny * ny >= limit_sq
        nx = torch.where(outside, 0.5 * (x + nx), nx)
        ny = torch.where(outside, 0.5 * (y + ny), ny)
        n_mx, n_my, n11, n12, n21, n22 = distort(coeffs, nx, ny)
        n_ex, n_ey = n_mx - mx, n_my - my
        n_error = n_ex * n_ex + n_ey * n_ey
        worse = n_error > error
        # a step that does not descend: a quarter of it instead (evaluated next round)
        qx, qy = 0.75 * x + 0.25 * nx, 0.75 * y + 0.25 * ny
        q_mx, q_my, q11, q12, q21, q22 = distort(coeffs, qx, qy)
        q_ex, q_ey = q_mx - mx, q_my - my
        take = moving & ~worse
        quarter = moving & worse
        x = torch.where(take, nx, torch.where(quarter, qx, x))
        y = torch.where(take, ny, torch.where(quarter, qy, y))
        ex = torch.where(take, n_ex, torch.where(quarter, q_ex, ex))
        ey = torch.where(take, n_ey, torch.where(quarter, q_ey, ey))
        j11 = torch.where(take, n11, torch.where(quarter, q11, j11))
        j12 = torch.where(take, n12, torch.where(quarter, q12, j12))
        j21 = torch.where(take, n21, torch.where(quarter, q21, j21))
        j22 = torch.where(take, n22, torch.where(quarter, q22, j22))
        error = ex * ex + ey * ey
        moving = moving & (torch.maximum(dx.abs(), dy.abs()) > 4 * eps * (x.abs() + y.abs()))
        if not bool(moving.any()):
            break
    s = x * x + y * y
    shrink = torch.where(
        s > limit_sq, r_top / detached_root(torch.where(s > limit_sq, s, 1.0)), 1.0
    )
    return x * shrink, y * shrink


@_undistort_op.register_fake
def _(k, mx, my, r_top, iterations):
    shape = torch.broadcast_shapes(mx.shape, r_top.shape)
    return mx.new_empty(shape), mx.new_empty(shape)


ITERATIONS = 20


def undistort(
    k: Sequence[Tensor], mx: Tensor, my: Tensor, r_top: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """``(x, y)`` with ``distort(k, x, y) = (mx, my)`` inside the disc ``|(x, y)| < r_top``
    (detached, per camera; at most ``limit(k)``), and where that converged: the mask of the
    unprojection. Differentiable in ``k`` and ``m`` (the implicit function theorem's gradient
    through one attached Newton step).

    Example:
        >>> k = coefficients(torch.tensor(0.0), numerator=(torch.tensor(0.1),))
        >>> x, y, ok = undistort(k, torch.tensor(1.1), torch.tensor(0.0), limit(k))
        >>> round(x.item(), 12), ok.item()
        (1.0, True)
    """
    eps = epsilon(mx.dtype)
    kd = [c.detach() for c in k]
    x, y = _undistort_op(
        torch.stack(torch.broadcast_tensors(*kd), -1),
        mx.detach(),
        my.detach(),
        r_top.detach(),
        ITERATIONS,
    )
    mxe, mye, j11, j12, j21, j22 = distort(k, x, y)
    j11, j12, j21, j22 = j11.detach(), j12.detach(), j21.detach(), j22.detach()
    ex, ey = mxe - mx, mye - my
    det = j11 * j22 - j12 * j21
    regular = det > math.sqrt(tiny(mx.dtype))
    det = torch.where(regular, det, 1.0)
    dx = (j22 * ex - j12 * ey) / det
    dy = (j11 * ey - j21 * ex) / det
    error = detached_root(ex.detach() ** 2 + ey.detach() ** 2)
    t = detached_root(mx.detach() ** 2 + my.detach() ** 2)
    s = x * x + y * y
    converged = (
        regular
        & (t < math.inf)
        & (error <= 32 * eps * (t + _size(kd, x, y)))
        & (s < r_top * r_top)
        # the root pins (x, y) down to half the digits (not at the disc's edge, where the
        # Jacobian is close to singular and a rounding of m moves it far)
        & (dx.detach() ** 2 + dy.detach() ** 2 <= eps * (1 + s))
    )
    x = newton_step(x, dx, 1.0, converged)
    y = newton_step(y, dy, 1.0, converged)
    return x, y, converged
