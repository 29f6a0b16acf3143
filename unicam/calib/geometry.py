"""Multi-view geometry on bearing vectors: rotations, essential matrix, triangulation, PnP.

Everything works on unit rays (bearing vectors) rather than normalised image coordinates, so
it holds for any central camera, fisheyes that see past 90 degrees included: a camera model
turns pixels into rays (``CameraModel.unproject``) and the geometry never sees a pixel.

Conventions: a pose ``(R, t)`` maps world points into the camera, ``X_cam = R X_world + t``;
the camera centre is ``-R^T t``. A relative pose ``(R, t)`` between views 1 and 2 maps view 1
into view 2, and the essential matrix ``E = [t]x R`` satisfies ``b2^T E b1 = 0`` for the rays
``b1``, ``b2`` of one point. Tensors are float64; random sampling takes a
``torch.Generator`` so that results are reproducible.
"""

from __future__ import annotations

import torch
from torch import Tensor

# one SO(3) exponential and logarithm for the whole library (re-exported here for the calibrator)
from ..geometry import so3_exp, so3_log

__all__ = [
    "angle_between",
    "decompose_essential",
    "epipolar_angle",
    "essential_eight_point",
    "essential_ransac",
    "pnp_dlt",
    "pnp_ransac",
    "relative_pose",
    "rotation_angle",
    "skew",
    "so3_exp",
    "so3_log",
    "tangent_basis",
    "triangulate",
]


def skew(v: Tensor) -> Tensor:
    """The cross-product matrices ``[v]x`` ``(*, 3, 3)`` of vectors ``(*, 3)``.

    Example:
        >>> skew(torch.tensor([1.0, 2.0, 3.0])) @ torch.tensor([0.0, 0.0, 1.0])
        tensor([ 2., -1.,  0.])
    """
    x, y, z = v.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), -1).reshape(*v.shape[:-1], 3, 3)


def rotation_angle(R: Tensor) -> Tensor:
    """The angle of rotations ``(*, 3, 3)`` in radians, ``(*)``.

    Example:
        >>> rotation_angle(so3_exp(torch.tensor([0.0, 0.5, 0.0], dtype=torch.float64)))
        tensor(0.5000, dtype=torch.float64)
    """
    trace = R.diagonal(dim1=-2, dim2=-1).sum(-1)
    return torch.acos(((trace - 1) / 2).clamp(-1.0, 1.0))


def angle_between(a: Tensor, b: Tensor) -> Tensor:
    """The angle between vectors ``(*, 3)`` (broadcast) in radians (``atan2`` of the cross
    and dot products: accurate for small angles too).

    Example:
        >>> angle_between(torch.tensor([1.0, 0.0, 0.0]), torch.tensor([1.0, 1.0, 0.0]))
        tensor(0.7854)
    """
    a, b = torch.broadcast_tensors(a, b)
    return torch.atan2(torch.linalg.cross(a, b).norm(dim=-1), (a * b).sum(-1))


def tangent_basis(b: Tensor) -> Tensor:
    """Two unit vectors orthogonal to each unit vector ``b`` ``(*, 3)`` and to each other:
    ``(*, 3, 2)``, the columns spanning the tangent plane of the sphere at ``b``.

    Example:
        >>> E = tangent_basis(torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64))
        >>> (E.transpose(-1, -2) @ E)[0], (E[0].T @ torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64))
        (tensor([[1., 0.],
                [0., 1.]], dtype=torch.float64), tensor([0., 0.], dtype=torch.float64))
    """
    # cross with the axis the vector is least aligned with
    axis = torch.zeros_like(b)
    smallest = b.abs().argmin(-1, keepdim=True)
    axis.scatter_(-1, smallest, 1.0)
    e1 = torch.linalg.cross(b, axis)
    e1 = e1 / e1.norm(dim=-1, keepdim=True)
    e2 = torch.linalg.cross(b, e1)
    return torch.stack((e1, e2), -1)


# ------------------------------------------------------------------------------------------------
# two views


def essential_eight_point(b1: Tensor, b2: Tensor, weight: Tensor | None = None) -> Tensor:
    """Essential matrices ``(*, 3, 3)`` from ray pairs ``(*, N, 3)`` (N >= 8) by the linear
    eight-point algorithm on ``b2^T E b1 = 0``, projected onto the essential manifold
    (singular values ``(1, 1, 0)``). Batched over ``*`` (RANSAC hypotheses).

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> X = torch.randn(20, 3, generator=g, dtype=torch.float64) + torch.tensor([0, 0, 5.0], dtype=torch.float64)
        >>> R, t = so3_exp(torch.tensor([0.1, -0.2, 0.05], dtype=torch.float64)), torch.tensor([1.0, 0, 0.2])
        >>> X2 = X @ R.T + t.double()
        >>> E = essential_eight_point(X / X.norm(dim=-1, keepdim=True), X2 / X2.norm(dim=-1, keepdim=True))
        >>> residual = (X2 / X2.norm(dim=-1, keepdim=True)) @ E * (X / X.norm(dim=-1, keepdim=True))
        >>> bool(residual.sum(-1).abs().max() < 1e-9)
        True
    """
    A = (b2[..., :, :, None] * b1[..., :, None, :]).reshape(*b1.shape[:-1], 9)
    if weight is not None:
        A = A * weight[..., None]
    # the right singular vector of A for its smallest singular value, via the 9 x 9 Gram matrix
    _, vectors = torch.linalg.eigh(A.transpose(-1, -2) @ A)
    E = vectors[..., :, 0].reshape(*b1.shape[:-2], 3, 3)
    U, _, Vh = torch.linalg.svd(E)
    diagonal = torch.tensor([1.0, 1.0, 0.0], dtype=E.dtype, device=E.device)
    return U @ torch.diag_embed(diagonal.expand(*E.shape[:-2], 3)) @ Vh


def epipolar_angle(E: Tensor, b1: Tensor, b2: Tensor) -> Tensor:
    """The larger of the two angles (radians) between a ray and its epipolar plane: ``b2``
    and the plane ``E b1`` spans in view 2, ``b1`` and ``E^T b2`` in view 1; ``(*, N)`` for
    essential matrices ``(*, 3, 3)`` and rays ``(*, N, 3)``.

    Example:
        >>> E = skew(torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64))  # a sideways step
        >>> b = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.6, 0.8]], dtype=torch.float64)
        >>> epipolar_angle(E, b, b)  # the same ray in both views lies in its plane
        tensor([0., 0.], dtype=torch.float64)
    """
    n2 = b1 @ E.transpose(-1, -2)  # E b1: the plane's normal in view 2
    n1 = b2 @ E  # E^T b2: in view 1
    tiny = torch.finfo(E.dtype).tiny
    s2 = (b2 * n2).sum(-1).abs() / n2.norm(dim=-1).clamp(min=tiny)
    s1 = (b1 * n1).sum(-1).abs() / n1.norm(dim=-1).clamp(min=tiny)
    return torch.asin(torch.maximum(s1, s2).clamp(max=1.0))


def essential_ransac(
    b1: Tensor,
    b2: Tensor,
    threshold: float,
    *,
    hypotheses: int = 512,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor]:
    """The essential matrix of ray pairs ``(N, 3)`` robust to outliers, and its inliers.

    Eight-point hypotheses on random samples are scored together (all in one batch) by a
    truncated square of each pair's angle to its epipolar plane (MSAC, ``threshold`` radians);
    the best is refined by an eight-point fit reweighted with a Cauchy loss of the angles.

    Returns:
        ``(E (3, 3), inliers (N,) bool)``.

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> X = torch.randn(100, 3, generator=g, dtype=torch.float64) + torch.tensor([0, 0, 5.0], dtype=torch.float64)
        >>> R, t = so3_exp(torch.tensor([0.0, 0.2, 0.0], dtype=torch.float64)), torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64)
        >>> b1 = X / X.norm(dim=-1, keepdim=True)
        >>> X2 = X @ R.T + t
        >>> b2 = X2 / X2.norm(dim=-1, keepdim=True)
        >>> b2[:10] = torch.roll(b2[:10], 1, 0)  # ten outliers
        >>> E, inliers = essential_ransac(b1, b2, 1e-3, generator=g)
        >>> int(inliers.sum()), bool(epipolar_angle(E, b1[10:], b2[10:]).max() < 1e-5)
        (90, True)
    """
    count = b1.shape[0]
    if count < 8:
        raise ValueError(f"the essential matrix needs at least 8 ray pairs, got {count}")
    g = generator or torch.Generator().manual_seed(0)
    samples = torch.rand(hypotheses, count, generator=g).argsort(-1)[:, :8]
    E = essential_eight_point(b1[samples], b2[samples])
    angles = epipolar_angle(E, b1[None], b2[None])
    # score by a truncated loss (MSAC) rather than the count alone: ties break towards the
    # hypothesis that fits its inliers better
    score = (angles.clamp(max=threshold) ** 2).sum(-1)
    best = E[score.argmin()]
    # local optimisation: the eight-point fit reweighted by a Cauchy loss of the angles, which
    # settles on the nearest minimum instead of on the luck of the best sample
    for _ in range(4):
        angle = epipolar_angle(best, b1, b2)
        weight = 1 / (1 + (angle / threshold) ** 2)
        if int((angle < threshold).sum()) < 8:
            break
        best = essential_eight_point(b1, b2, weight)
    inliers = epipolar_angle(best, b1, b2) < threshold
    return best, inliers


def decompose_essential(E: Tensor) -> tuple[Tensor, Tensor]:
    """The four relative poses of an essential matrix: ``(R (4, 3, 3), t (4, 3))``, t unit.

    Example:
        >>> R, t = so3_exp(torch.tensor([0.1, 0.2, 0.0], dtype=torch.float64)), torch.tensor([0.6, 0.0, 0.8], dtype=torch.float64)
        >>> Rs, ts = decompose_essential(skew(t) @ R)
        >>> any(torch.allclose(Ri, R, atol=1e-12) and torch.allclose(ti, t) for Ri, ti in zip(Rs, ts))
        True
    """
    U, _, Vh = torch.linalg.svd(E)
    if torch.linalg.det(U) < 0:
        U = -U
    if torch.linalg.det(Vh) < 0:
        Vh = -Vh
    W = torch.tensor([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], dtype=E.dtype)
    R1, R2 = U @ W @ Vh, U @ W.T @ Vh
    t = U[:, 2]
    return torch.stack((R1, R1, R2, R2)), torch.stack((t, -t, t, -t))


def _two_view_depths(R: Tensor, t: Tensor, b1: Tensor, b2: Tensor) -> tuple[Tensor, Tensor]:
    """Depths ``(lambda1, lambda2)`` along the rays of the midpoint triangulation of
    ``lambda2 b2 = R lambda1 b1 + t``, per pose candidate ``(C, N)``."""
    Rb1 = b1 @ R.transpose(-1, -2)  # (C, N, 3)
    b2 = b2.expand_as(Rb1)
    # least squares in (l1, l2): [Rb1, -b2] (l1, l2)^T = -t
    a11 = (Rb1 * Rb1).sum(-1)
    a12 = -(Rb1 * b2).sum(-1)
    a22 = (b2 * b2).sum(-1)
    r1 = -(Rb1 * t[:, None]).sum(-1)
    r2 = (b2 * t[:, None]).sum(-1)
    det = a11 * a22 - a12 * a12
    det = torch.where(det.abs() < 1e-12, torch.full_like(det, 1e-12), det)
    return (a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det


def relative_pose(E: Tensor, b1: Tensor, b2: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """The relative pose ``(R, t)`` (unit ``t``) of the four an essential matrix allows that
    puts the most points in front of both views (cheirality), and that mask ``(N,)``.

    Example:
        >>> g = torch.Generator().manual_seed(1)
        >>> X = torch.randn(50, 3, generator=g, dtype=torch.float64) + torch.tensor([0, 0, 6.0])
        >>> R = so3_exp(torch.tensor([0.05, 0.3, -0.1], dtype=torch.float64))
        >>> t = torch.tensor([0.6, -0.1, 0.2], dtype=torch.float64)
        >>> X2 = X @ R.T + t
        >>> b1, b2 = X / X.norm(dim=-1, keepdim=True), X2 / X2.norm(dim=-1, keepdim=True)
        >>> R_, t_, front = relative_pose(essential_eight_point(b1, b2), b1, b2)
        >>> bool(torch.allclose(R_, R)), bool(torch.allclose(t_, t / t.norm())), bool(front.all())
        (True, True, True)
    """
    Rs, ts = decompose_essential(E)
    l1, l2 = _two_view_depths(Rs, ts, b1, b2)
    front = (l1 > 0) & (l2 > 0)
    best = int(front.sum(-1).argmax())
    return Rs[best], ts[best], front[best]


# ------------------------------------------------------------------------------------------------
# triangulation


def triangulate(
    directions: Tensor, centres: Tensor, weight: Tensor | None = None
) -> tuple[Tensor, Tensor]:
    """Multi-view midpoint triangulation: the point nearest (in least squares) to every ray.

    Args:
        directions: ``(M, L, 3)`` unit ray directions in the world frame, ``L`` views a point.
        centres: ``(M, L, 3)`` the views' centres in the world frame.
        weight: ``(M, L)`` 1 for a view that sees the point, 0 for padding (default all 1).

    Returns:
        ``(points (M, 3), parallax (M,))``: the parallax is the largest angle between two of a
        point's rays, in radians (a point with none to speak of is poorly determined).

    Example:
        >>> X = torch.tensor([[0.5, -0.2, 4.0]], dtype=torch.float64)
        >>> centres = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0], [0.0, 1.0, 0]]], dtype=torch.float64)
        >>> rays = X[:, None] - centres
        >>> point, parallax = triangulate(rays / rays.norm(dim=-1, keepdim=True), centres)
        >>> bool(torch.allclose(point, X)), round(torch.rad2deg(parallax).item(), 1)
        (True, 19.6)
    """
    if weight is None:
        weight = torch.ones(directions.shape[:-1], dtype=directions.dtype)
    eye = torch.eye(3, dtype=directions.dtype, device=directions.device)
    P = eye - directions[..., :, None] * directions[..., None, :]  # (M, L, 3, 3)
    P = P * weight[..., None, None]
    A = P.sum(-3)
    b = (P @ centres[..., None]).sum(-3)[..., 0]
    # a tiny ridge keeps parallel rays (no parallax) solvable; they are reported by parallax
    A = A + 1e-12 * eye
    points = torch.linalg.solve(A, b[..., None])[..., 0]
    # largest angle to the ray farthest from the mean direction (cheap bound of the largest pair)
    mean = (directions * weight[..., None]).sum(-2)
    mean = mean / mean.norm(dim=-1, keepdim=True).clamp(min=1e-300)
    spread = angle_between(directions, mean[..., None, :].expand_as(directions))
    spread = torch.where(weight > 0, spread, torch.zeros_like(spread))
    farthest = spread.argmax(-1)
    pick = directions.gather(-2, farthest[..., None, None].expand(*farthest.shape, 1, 3))
    pair = angle_between(directions, pick.expand_as(directions))
    parallax = torch.where(weight > 0, pair, torch.zeros_like(pair)).amax(-1)
    return points, parallax


# ------------------------------------------------------------------------------------------------
# absolute pose from rays


def pnp_dlt(bearings: Tensor, points: Tensor) -> tuple[Tensor, Tensor]:
    """The pose ``(R, t)`` with ``bearings ~ R points + t`` by the direct linear transform on
    rays: ``b x (R X + t) = 0`` is linear in the 12 entries of ``[R | t]``.

    Args:
        bearings: ``(*, N, 3)`` unit rays in the camera, N >= 6.
        points: ``(*, N, 3)`` the same points in the world.

    Returns:
        ``(R (*, 3, 3), t (*, 3))``, batched over ``*`` (RANSAC hypotheses).

    Example:
        >>> g = torch.Generator().manual_seed(2)
        >>> X = torch.randn(12, 3, generator=g, dtype=torch.float64) * 2
        >>> R = so3_exp(torch.tensor([2.0, -1.0, 0.5], dtype=torch.float64))
        >>> t = torch.tensor([0.1, 0.2, 9.0], dtype=torch.float64)
        >>> Xc = X @ R.T + t
        >>> R_, t_ = pnp_dlt(Xc / Xc.norm(dim=-1, keepdim=True), X)
        >>> bool(torch.allclose(R_, R)), bool(torch.allclose(t_, t))
        (True, True)
    """
    mean = points.mean(-2, keepdim=True)
    scale = (points - mean).norm(dim=-1).mean(-1, keepdim=True)[..., None].clamp(min=1e-12)
    X = (points - mean) / scale
    Xh = torch.cat((X, torch.ones_like(X[..., :1])), -1)  # (*, N, 4)
    S = skew(bearings)  # (*, N, 3, 3)
    # rows of [b]x M Xh = 0 in vec(M) (row-major M, 3 x 4): coefficient S[i, j] Xh[k]
    A = (S[..., :, :, None] * Xh[..., :, None, None, :]).reshape(*bearings.shape[:-2], -1, 12)
    _, vectors = torch.linalg.eigh(A.transpose(-1, -2) @ A)
    M = vectors[..., :, 0].reshape(*bearings.shape[:-2], 3, 4)
    U, s, Vh = torch.linalg.svd(M[..., :3])
    R = U @ Vh
    sign = torch.sign(torch.linalg.det(R))
    R = R * sign[..., None, None]
    factor = sign / s.mean(-1)
    t = M[..., 3] * factor[..., None]
    # undo the normalisation: R X' + t = (R X - R mean) / scale + t, so multiply by scale
    t = t * scale[..., 0] - (R @ mean.transpose(-1, -2))[..., 0]
    return R, t


def _ray_angle(R: Tensor, t: Tensor, bearings: Tensor, points: Tensor) -> Tensor:
    """The angle between each ray and the direction to its point, ``(*, N)``."""
    Xc = points @ R.transpose(-1, -2) + t[..., None, :]
    return angle_between(Xc, bearings.expand_as(Xc))


def pnp_ransac(
    bearings: Tensor,
    points: Tensor,
    threshold: float,
    *,
    hypotheses: int = 256,
    generator: torch.Generator | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """The pose from rays ``(N, 3)`` and world points ``(N, 3)`` robust to outliers:
    six-point DLT hypotheses scored together by a truncated angular error (``threshold`` in
    radians), the best refitted on its inliers and polished by Gauss-Newton on the rays'
    tangent-plane error.

    Returns:
        ``(R (3, 3), t (3,), inliers (N,) bool)``.

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> X = torch.randn(60, 3, generator=g, dtype=torch.float64) + torch.tensor([0, 0, 5.0], dtype=torch.float64)
        >>> R, t = so3_exp(torch.tensor([0.0, 0.3, 0.1], dtype=torch.float64)), torch.tensor([0.2, -0.1, 0.3], dtype=torch.float64)
        >>> Xc = X @ R.T + t
        >>> rays = Xc / Xc.norm(dim=-1, keepdim=True)
        >>> R_, t_, inliers = pnp_ransac(rays, X, 1e-3, generator=g)
        >>> bool(torch.allclose(R_, R, atol=1e-9)), bool(torch.allclose(t_, t, atol=1e-9))
        (True, True)
    """
    count = bearings.shape[0]
    if count < 6:
        raise ValueError(f"the pose from rays needs at least 6 points, got {count}")
    g = generator or torch.Generator().manual_seed(0)
    samples = torch.rand(hypotheses, count, generator=g).argsort(-1)[:, :6]
    R, t = pnp_dlt(bearings[samples], points[samples])
    angles = _ray_angle(R, t, bearings[None], points[None])
    score = (angles.clamp(max=threshold) ** 2).sum(-1)
    best = int(score.argmin())
    R, t = R[best], t[best]
    inliers = _ray_angle(R, t, bearings, points) < threshold
    for _ in range(2):
        if int(inliers.sum()) < 6:
            break
        R, t = pnp_dlt(bearings[inliers], points[inliers])
        R, t = refine_pose(R, t, bearings[inliers], points[inliers])
        inliers = _ray_angle(R, t, bearings, points) < threshold
    return R, t, inliers


def refine_pose(
    R: Tensor, t: Tensor, bearings: Tensor, points: Tensor, iterations: int = 10
) -> tuple[Tensor, Tensor]:
    """Gauss-Newton on the tangent-plane error of rays ``(N, 3)`` to their points ``(N, 3)``
    (left perturbations ``R <- exp(w) R``, ``t <- exp(w) t + v``)."""
    E = tangent_basis(bearings)  # (N, 3, 2)
    for _ in range(iterations):
        Xc = points @ R.T + t
        norm = Xc.norm(dim=-1, keepdim=True)
        d = Xc / norm
        r = (E.transpose(-1, -2) @ d[..., None])[..., 0]  # (N, 2)
        # d(d)/dXc = (I - d d^T) / |Xc|; dXc/dw = -[Xc]x, dXc/dv = I
        P = (torch.eye(3, dtype=R.dtype) - d[..., :, None] * d[..., None, :]) / norm[..., None]
        J = (
            E.transpose(-1, -2)
            @ P
            @ torch.cat((-skew(Xc), torch.eye(3, dtype=R.dtype).expand_as(P)), -1)
        )
        H = (J.transpose(-1, -2) @ J).sum(0)
        g = (J.transpose(-1, -2) @ r[..., None]).sum(0)
        step = -torch.linalg.solve(H + 1e-12 * torch.eye(6, dtype=R.dtype), g)[:, 0]
        turn = so3_exp(step[:3])
        R, t = turn @ R, turn @ t + step[3:]
        if float(step.norm()) < 1e-12:
            break
    return R, t
