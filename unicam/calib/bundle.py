"""Bundle adjustment with learnable intrinsics: Levenberg-Marquardt on a Schur complement.

The unknowns are the camera's intrinsics (``CameraModel.params``, the free ones), one pose
per keyframe (``X_cam = R X_world + t``, updated by left perturbations ``R <- exp(w) R``,
``t <- exp(w) t + v``) and one point per track, anchored in its first keyframe as a unit
bearing ``b`` and an inverse range ``rho``: the point in keyframe ``k`` is, up to the
positive factor ``1 / rho`` that a central camera does not see,

    X_k ~ R_ka b + rho t_ka,    (R_ka, t_ka) = T_k T_a^-1,

so far points (``rho -> 0``) stay well-posed, and rays beyond 90 degrees from the axis are as
good as any. Every observation, the anchor's included, is a residual ``project(X_k) - pixel``
with a robust loss (Huber or Cauchy, by iteratively reweighted least squares).

The Jacobians of the projection come from the camera model itself
(``CameraModel.project_jacobian``); the pose and point parts are written out. The points'
3 x 3 blocks are eliminated by a Schur complement: the reduced camera system (intrinsics and
poses) is dense, ``P + 6 K`` unknowns, and is built from the tracks' blocks pair by pair
(tracks see few keyframes, so it costs the sum of the squared track lengths, not the dense
Jacobian's size). Damping is Marquardt's (``lambda diag(H)``, points included), the gauge is
fixed by holding the first pose and the distance between the first two camera centres.
The intrinsics are released through a basis (all focal lengths as one scale, then the
linear part, then everything) and clamped into the model's bounds after each step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from ..base import CameraModel
from .geometry import skew, so3_exp, tangent_basis

__all__ = [
    "BundleResult",
    "Reconstruction",
    "adjust",
    "intrinsics_basis",
    "intrinsics_covariance",
    "neutral_prior",
    "robust_weights",
]

F64 = torch.float64


@dataclass
class Reconstruction:
    """Everything bundle adjustment changes and the observations it fits, float64.

    Attributes:
        model: the camera model class.
        size: the image size ``(width, height)``.
        params: ``(P,)`` intrinsics in the order of ``model.param_names``.
        R: ``(K, 3, 3)`` keyframe rotations (world to camera).
        t: ``(K, 3)`` keyframe translations.
        bearing: ``(M, 3)`` each track's unit ray in its anchor keyframe.
        inverse_depth: ``(M,)`` each track's inverse range from its anchor.
        anchor: ``(M,)`` long, each track's anchor keyframe.
        track: ``(N,)`` long, the track of each observation.
        frame: ``(N,)`` long, the keyframe of each observation.
        pixel: ``(N, 2)`` the observed pixel.

    Example:
        Three views of 80 points, the camera's focal length 20 % too long:

        >>> import torch
        >>> from unicam import Pinhole
        >>> from unicam.calib.geometry import so3_exp
        >>> camera = Pinhole(200.0, 200.0, 160.0, 120.0, size=(320, 240), dtype=torch.float64)
        >>> g = torch.Generator().manual_seed(0)
        >>> X = torch.rand(80, 3, generator=g, dtype=torch.float64) * 4 - 2 + torch.tensor([0, 0, 6.0], dtype=torch.float64)
        >>> R = so3_exp(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.15, 0.0], [0.1, -0.1, 0.05]], dtype=torch.float64))
        >>> t = torch.tensor([[0.0, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.3, 0.4, 0.1]], dtype=torch.float64)
        >>> pixels, _ = camera.project((R[:, None] @ X[None, ..., None])[..., 0] + t[:, None])
        >>> rho = 1 / X.norm(dim=-1)  # every point anchored in keyframe 0 (the identity)
        >>> recon = Reconstruction(Pinhole, (320, 240), torch.tensor([240.0, 240.0, 150.0, 125.0],
        ...     dtype=torch.float64), R, t, X * rho[:, None], rho, torch.zeros(80, dtype=torch.long),
        ...     torch.arange(80).repeat(3), torch.arange(3).repeat_interleave(80), pixels.reshape(-1, 2))
        >>> recon.camera()
        Pinhole(fx=240, fy=240, cx=150, cy=125, size=(320, 240), dtype=torch.float64)
        >>> float(recon.residuals()[0].norm(dim=-1).mean()) > 1
        True
    """

    model: type[CameraModel]
    size: tuple[int, int]
    params: Tensor
    R: Tensor
    t: Tensor
    bearing: Tensor
    inverse_depth: Tensor
    anchor: Tensor
    track: Tensor
    frame: Tensor
    pixel: Tensor

    def camera(self) -> CameraModel:
        """The current camera (float64, with the image size)."""
        return self.model.from_params(self.params.clone(), self.size, check=False)

    def points_in_frames(self, observations: Tensor) -> Tensor:
        """``X_k ~ R_ka b + rho t_ka`` for the given observations ``(n,)``: ``(n, 3)``."""
        i, k = self.track[observations], self.frame[observations]
        a = self.anchor[i]
        R_ka = self.R[k] @ self.R[a].transpose(-1, -2)
        t_ka = self.t[k] - (R_ka @ self.t[a][..., None])[..., 0]
        return (R_ka @ self.bearing[i][..., None])[..., 0] + self.inverse_depth[i, None] * t_ka

    def residuals(self, observations: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """``(project(X_k) - pixel (n, 2), valid (n,))`` for the given observations (all when
        None). A point behind its anchor (``rho < 0``) is invalid."""
        if observations is None:
            observations = torch.arange(self.track.shape[0])
        X = self.points_in_frames(observations)
        pixels, valid = self.camera().project(X)
        valid = valid & (self.inverse_depth[self.track[observations]] >= 0)
        return pixels - self.pixel[observations], valid

    def clone(self) -> Reconstruction:
        fields = {
            name: (value.clone() if isinstance(value, Tensor) else value)
            for name, value in self.__dict__.items()
        }
        return Reconstruction(**fields)


def robust_weights(norm: Tensor, loss: str, scale: float) -> tuple[Tensor, Tensor]:
    """``(rho(s), w(s))`` of a robust loss of residual norms ``s``: the cost (``s^2`` near 0)
    and the weight of iteratively reweighted least squares, ``rho'(s) / (2 s)``.

    ``"huber"``: quadratic up to ``scale`` pixels, linear beyond; ``"cauchy"``:
    ``scale^2 log(1 + s^2 / scale^2)``; ``"l2"``: plain squares.

    Example:
        >>> cost, weight = robust_weights(torch.tensor([0.5, 4.0]), "huber", 1.0)
        >>> cost, weight
        (tensor([0.2500, 7.0000]), tensor([1.0000, 0.2500]))
    """
    if loss == "l2":
        return norm * norm, torch.ones_like(norm)
    if loss == "huber":
        inside = norm <= scale
        cost = torch.where(inside, norm * norm, 2 * scale * norm - scale * scale)
        weight = torch.where(inside, 1.0, scale / norm.clamp(min=1e-300))
        return cost, weight
    if loss == "cauchy":
        ratio = (norm / scale) ** 2
        return scale * scale * torch.log1p(ratio), 1 / (1 + ratio)
    raise ValueError(f"loss must be 'huber', 'cauchy' or 'l2', got {loss!r}")


def intrinsics_basis(model: type[CameraModel], params: Tensor, release: str) -> Tensor:
    """The columns ``(P, Q)`` along which intrinsics move in a stage: ``"none"``; ``"focal"``
    (one column: both focal lengths in proportion); ``"linear"`` (fx, fy, cx, cy); ``"shape"``
    (all but the principal point); ``"all"``; or a comma-separated list of parameter names.

    Example:
        >>> from unicam import UCM
        >>> intrinsics_basis(UCM, torch.tensor([300.0, 310.0, 320.0, 240.0, 0.6]), "focal").T
        tensor([[300., 310.,   0.,   0.,   0.]])
    """
    count = len(model.param_names)
    eye = torch.eye(count, dtype=params.dtype)
    if release == "none":
        return eye[:, :0]
    if release == "focal":
        column = torch.zeros(count, dtype=params.dtype)
        column[:2] = params[:2]
        return column[:, None]
    if release == "linear":
        return eye[:, :4]
    if release == "shape":  # everything but the principal point
        return eye[:, [0, 1, *range(4, count)]]
    if release == "all":
        return eye
    names = [name.strip() for name in release.split(",") if name.strip()]
    unknown = [name for name in names if name not in model.param_names]
    if unknown or not names:
        raise ValueError(
            f"release must be none, focal, linear, all or names of {list(model.param_names)}, "
            f"got {release!r}"
        )
    return eye[:, [model.param_names.index(name) for name in names]]


def neutral_prior(model: type[CameraModel], scale: float = 1.0) -> dict[str, tuple[float, float]]:
    """Weak Gaussian priors on the shape parameters (those after ``fx, fy, cx, cy``): mean the
    neutral value (``CameraModel.default_extra``), standard deviation ``scale`` times half the
    parameter's interval where it is bounded on both sides (alpha: 0.5, xi: 1), ``scale``
    otherwise. Directions the data determine do not feel them; along the ones they leave open
    (DS's focal length, xi and alpha trade off over a moderate field of view) they keep the
    parameters near neutral instead of letting them drift.

    Example:
        >>> from unicam import DS
        >>> neutral_prior(DS)
        {'xi': (0.0, 1.0), 'alpha': (0.5, 0.5)}
    """
    prior = {}
    for name, mean in zip(model.param_names[4:], model.default_extra(), strict=True):
        bound = model.bound(name)
        both = math.isfinite(bound.low) and math.isfinite(bound.high)
        prior[name] = (mean, scale * ((bound.high - bound.low) / 2 if both else 1.0))
    return prior


def _clamp_to_bounds(model: type[CameraModel], params: Tensor) -> tuple[Tensor, Tensor]:
    """``params`` clamped a hair inside each bound, and which ones were clamped ``(P,)``."""
    params = params.clone()
    clamped = torch.zeros(params.shape, dtype=torch.bool)
    for index, name in enumerate(model.param_names):
        bound = model.bound(name)
        low, high = bound.low, bound.high
        if name in ("fx", "fy"):
            low = 1e-3
        margin = 1e-9 * max(1.0, abs(low) if math.isfinite(low) else 1.0)
        lo = low + margin if math.isfinite(low) else -math.inf
        hi = high - margin if math.isfinite(high) else math.inf
        value = float(params[index])
        if value < lo or value > hi:
            params[index] = min(max(value, lo), hi)
            clamped[index] = True
    return params, clamped


def _pairs_within(groups: Tensor) -> tuple[Tensor, Tensor]:
    """All ordered pairs ``(i, j)`` of entries with the same group id (``groups`` sorted)."""
    count = groups.shape[0]
    if count == 0:
        empty = torch.zeros(0, dtype=torch.long)
        return empty, empty
    _, sizes = torch.unique_consecutive(groups, return_counts=True)
    starts = torch.cumsum(sizes, 0) - sizes
    size_of = torch.repeat_interleave(sizes, sizes)  # per entry: its group's size
    start_of = torch.repeat_interleave(starts, sizes)
    first = torch.repeat_interleave(torch.arange(count), size_of)
    offsets = torch.cumsum(size_of, 0) - size_of
    position = torch.arange(int(size_of.sum())) - torch.repeat_interleave(offsets, size_of)
    second = torch.repeat_interleave(start_of, size_of) + position
    return first, second


@dataclass
class _System:
    """The weighted normal equations at one linearisation point, in block form."""

    cost: float
    Q: int
    F: int
    H_cc: Tensor  # (Q, Q)
    H_cf: Tensor  # (Q, F, 6)
    H_ff: Tensor  # (F, F, 6, 6)
    g_c: Tensor  # (Q,)
    g_f: Tensor  # (F, 6)
    H_ll: Tensor  # (m, 3, 3) free points
    g_l: Tensor  # (m, 3)
    W_c: Tensor  # (m, Q, 3)
    entry_point: Tensor  # (E,) free-point index of each coupling entry
    entry_slot: Tensor  # (E,) free-frame slot
    W_e: Tensor  # (E, 6, 3)
    pair_first: Tensor  # (pairs,) entry indices with the same point
    pair_second: Tensor


class _Problem:
    """The fixed structure of one adjustment: which observations, frames, points, and how the
    intrinsics move."""

    def __init__(
        self,
        recon: Reconstruction,
        observations: Tensor,
        frames_free: Tensor,
        points_free: Tensor,
        basis: Tensor,
        gauge: tuple[int, int] | None,
        loss: str,
        scale: float,
    ) -> None:
        self.recon = recon
        self.obs = observations
        self.basis = basis
        self.loss, self.scale = loss, scale
        count = len(recon.model.param_names)
        self.prior_mean = torch.zeros(count, dtype=F64)
        self.prior_weight = torch.zeros(count, dtype=F64)
        frames_free = frames_free.clone()
        self.scale_frame = None
        if gauge is not None:
            first, second = gauge
            frames_free[first] = False
            if frames_free[second]:
                self.scale_frame = second
        self.frame_slot = torch.full((recon.R.shape[0],), -1, dtype=torch.long)
        free_frames = torch.nonzero(frames_free)[:, 0]
        self.free_frames = free_frames
        self.frame_slot[free_frames] = torch.arange(free_frames.shape[0])
        self.gauge = gauge
        free_points = torch.nonzero(points_free)[:, 0]
        self.free_points = free_points
        self.point_slot = torch.full((recon.bearing.shape[0],), -1, dtype=torch.long)
        self.point_slot[free_points] = torch.arange(free_points.shape[0])
        track = recon.track[observations]
        frame = recon.frame[observations]
        anchor = recon.anchor[track]
        self.k_slot = self.frame_slot[frame]
        self.a_slot = self.frame_slot[anchor]
        self.self_obs = frame == anchor
        self.l_slot = self.point_slot[track]
        # coupling entries (point, frame): one per observation in a free frame other than the
        # anchor (its J_k), one per free point whose anchor frame is free (the J_a of all its
        # observations, summed)
        obs_entry = (self.l_slot >= 0) & (self.k_slot >= 0) & ~self.self_obs
        anchor_of = self.frame_slot[recon.anchor[free_points]]
        point_entry = anchor_of >= 0
        entry_point = torch.cat((self.l_slot[obs_entry], torch.nonzero(point_entry)[:, 0]))
        entry_slot = torch.cat((self.k_slot[obs_entry], anchor_of[point_entry]))
        self.obs_entry = torch.nonzero(obs_entry)[:, 0]
        self.point_entry = torch.nonzero(point_entry)[:, 0]
        order = torch.argsort(entry_point, stable=True)
        self.entry_order = order
        self.entry_point = entry_point[order]
        self.entry_slot = entry_slot[order]
        self.pair_first, self.pair_second = _pairs_within(self.entry_point)

    @property
    def Q(self) -> int:
        return self.basis.shape[1]

    @property
    def F(self) -> int:
        return self.free_frames.shape[0]

    # --------------------------------------------------------------------------------------

    def set_prior(self, recon: Reconstruction, prior: dict[str, tuple[float, float]]) -> None:
        """Gaussian priors ``{name: (mean, std)}`` on intrinsics, weighed against the data by
        the current residuals' variance (so that a prior of standard deviation ``std`` counts
        as it would in a likelihood whose pixel noise is what the residuals show)."""
        names = recon.model.param_names
        r, valid = recon.residuals(self.obs)
        norm = r.norm(dim=-1)[valid]
        # per-axis variance from the median residual norm (Rayleigh: median = 1.1774 sigma)
        variance = (float(norm.median()) / math.sqrt(2 * math.log(2))) ** 2 if norm.numel() else 1.0
        variance = max(variance, 1e-12)
        for name, (mean, std) in prior.items():
            index = names.index(name)
            self.prior_mean[index] = mean
            self.prior_weight[index] = variance / std**2

    def _prior_cost(self, params: Tensor) -> float:
        return float((self.prior_weight * (params - self.prior_mean) ** 2).sum())

    def cost(self, recon: Reconstruction) -> float:
        r, valid = recon.residuals(self.obs)
        rho, _ = robust_weights(r.norm(dim=-1), self.loss, self.scale)
        penalty, _ = robust_weights(
            torch.tensor(100.0 * self.scale, dtype=F64), self.loss, self.scale
        )
        return float(torch.where(valid, rho, penalty).sum()) + self._prior_cost(recon.params)

    def linearise(self, recon: Reconstruction) -> _System:
        obs = self.obs
        n = obs.shape[0]
        i, k = recon.track[obs], recon.frame[obs]
        a = recon.anchor[i]
        R_ka = recon.R[k] @ recon.R[a].transpose(-1, -2)
        t_ka = recon.t[k] - (R_ka @ recon.t[a][..., None])[..., 0]
        b = recon.bearing[i]
        rho = recon.inverse_depth[i]
        X = (R_ka @ b[..., None])[..., 0] + rho[:, None] * t_ka
        pixels, Jx, Jp, valid = recon.camera().project_jacobian(X)
        valid = valid & (rho >= 0)
        r = pixels - recon.pixel[obs]
        norm = r.norm(dim=-1)
        rho_cost, w = robust_weights(norm, self.loss, self.scale)
        penalty, _ = robust_weights(
            torch.tensor(100.0 * self.scale, dtype=F64), self.loss, self.scale
        )
        cost = float(torch.where(valid, rho_cost, penalty).sum()) + self._prior_cost(recon.params)
        sw = torch.where(valid, w.sqrt(), 0.0)
        r = r * sw[:, None]
        Jx = Jx * sw[:, None, None]
        eye = torch.eye(3, dtype=F64).expand(n, 3, 3)
        # poses: dX/dw_k = -[X]x, dX/dv_k = rho I; dX/dw_a = R_ka [b]x, dX/dv_a = -rho R_ka
        J_k = Jx @ torch.cat((-skew(X), rho[:, None, None] * eye), -1)
        J_a = Jx @ torch.cat((R_ka @ skew(b), -rho[:, None, None] * R_ka), -1)
        # the anchor's own observation X = b moves with no pose (the two terms above cancel)
        moving = (~self.self_obs).to(F64)[:, None, None]
        J_k, J_a = J_k * moving, J_a * moving
        if self.scale_frame is not None:
            J_k, J_a = self._fix_scale(recon, k, a, J_k, J_a)
        # the point: bearing b <- normalise(b + E d), inverse depth rho <- rho + d_rho
        E = tangent_basis(b)
        J_l = Jx @ torch.cat((R_ka @ E, t_ka[..., None]), -1)  # (n, 2, 3)
        J_c = Jp * sw[:, None, None] @ self.basis  # (n, 2, Q)
        Q, F = self.Q, self.F
        Jt = lambda J: J.transpose(-1, -2)  # noqa: E731
        # the camera side
        H_cc = torch.einsum("nip,niq->pq", J_c, J_c)
        g_c = torch.einsum("nip,ni->p", J_c, r)
        if Q:  # the priors: cost w (p - mean)^2, its Jacobian sqrt(w) along the basis
            H_cc = H_cc + self.basis.T @ (self.prior_weight[:, None] * self.basis)
            g_c = g_c + self.basis.T @ (self.prior_weight * (recon.params - self.prior_mean))
        H_ff = torch.zeros(F * F, 36, dtype=F64)
        H_cf = torch.zeros(F, Q * 6, dtype=F64)
        g_f = torch.zeros(F, 6, dtype=F64)
        kk, aa = self.k_slot, self.a_slot
        moving = ~self.self_obs
        for J, slot in ((J_k, kk), (J_a, aa)):
            use = (slot >= 0) & moving
            s, Ju = slot[use], J[use]
            H_ff.index_add_(0, s * F + s, (Jt(Ju) @ Ju).reshape(-1, 36))
            g_f.index_add_(0, s, (Jt(Ju) @ r[use][..., None])[..., 0])
            if Q:
                H_cf.index_add_(0, s, (Jt(J_c[use]) @ Ju).reshape(-1, Q * 6))
        both = (kk >= 0) & (aa >= 0) & moving
        cross = (Jt(J_k[both]) @ J_a[both]).reshape(-1, 36)
        H_ff.index_add_(0, kk[both] * F + aa[both], cross)
        H_ff.index_add_(
            0, aa[both] * F + kk[both], cross.reshape(-1, 6, 6).transpose(-1, -2).reshape(-1, 36)
        )
        # the points
        m = self.free_points.shape[0]
        use = self.l_slot >= 0
        ls = self.l_slot[use]
        J_lu = J_l[use]
        H_ll = torch.zeros(m, 3, 3, dtype=F64).index_add_(0, ls, Jt(J_lu) @ J_lu)
        g_l = torch.zeros(m, 3, dtype=F64).index_add_(0, ls, (Jt(J_lu) @ r[use][..., None])[..., 0])
        W_c = torch.zeros(m, Q, 3, dtype=F64)
        if Q:
            W_c.index_add_(0, ls, Jt(J_c[use]) @ J_lu)
        W_obs = Jt(J_k[self.obs_entry]) @ J_l[self.obs_entry]
        W_anchor = torch.zeros(m, 6, 3, dtype=F64).index_add_(0, ls, Jt(J_a[use]) @ J_lu)
        W_e = torch.cat((W_obs, W_anchor[self.point_entry]))[self.entry_order]
        return _System(
            cost=cost,
            Q=Q,
            F=F,
            H_cc=H_cc,
            H_cf=H_cf.reshape(F, Q, 6).permute(1, 0, 2),
            H_ff=H_ff.reshape(F, F, 6, 6),
            g_c=g_c,
            g_f=g_f,
            H_ll=H_ll,
            g_l=g_l,
            W_c=W_c,
            entry_point=self.entry_point,
            entry_slot=self.entry_slot,
            W_e=W_e,
            pair_first=self.pair_first,
            pair_second=self.pair_second,
        )

    def _fix_scale(self, recon, k, a, J_k, J_a):
        """Remove the scale of the reconstruction: the second gauge frame's translation may
        not change the distance between its centre and the first's (that column is zeroed;
        the solver then holds it at zero)."""
        first, second = self.gauge
        centre = lambda f: -(recon.R[f].T @ recon.t[f])  # noqa: E731
        offset = centre(second) - centre(first)
        direction = recon.R[second] @ (offset / offset.norm().clamp(min=1e-300))
        # v = N d + u d_u with u the scale direction: rotate the v columns into (N, u)
        basis = torch.cat((tangent_basis(direction[None])[0], direction[:, None]), -1)
        rotate = torch.eye(6, dtype=F64)
        rotate[3:, 3:] = basis
        self._scale_rotation = rotate
        for J, f in ((J_k, k), (J_a, a)):
            hit = f == second
            if bool(hit.any()):
                turned = J[hit] @ rotate
                turned[..., 5] = 0
                J[hit] = turned
        return J_k, J_a

    # --------------------------------------------------------------------------------------

    def solve(
        self, system: _System, damping: float, dense: bool | None = None
    ) -> tuple[Tensor, Tensor, Tensor] | None:
        """The damped Gauss-Newton step ``(d_intrinsics (Q,), d_frames (F, 6), d_points
        (m, 3))`` through the Schur complement, or None if the reduced system is not
        positive definite."""
        Q, F = system.Q, system.F
        H_ll = system.H_ll + damping * torch.diag_embed(
            system.H_ll.diagonal(dim1=-2, dim2=-1).clamp(min=1e-9)
        )
        H_ll_inv, info = torch.linalg.inv_ex(H_ll)
        if bool((info != 0).any()):
            return None
        # Marquardt damping of the camera side too (its diagonal before the reduction, as
        # damping the full system would); a held (gauge) unknown gets a unit diagonal
        slots = torch.arange(F)
        diagonal = torch.cat(
            (
                system.H_cc.diagonal(),
                system.H_ff[slots, slots].diagonal(dim1=-2, dim2=-1).reshape(-1),
            )
        )
        S, rhs = _reduce(system, H_ll_inv, damping * diagonal.clamp(min=1e-9), dense)
        held = self._held(Q, F)
        S[held, :] = 0
        S[:, held] = 0
        S[held, held] = 1
        rhs[held] = 0
        L, info = torch.linalg.cholesky_ex(S)
        if int(info) != 0:
            return None
        step = -torch.cholesky_solve(rhs[:, None], L)[:, 0]
        d_c, d_f = step[:Q], step[Q:].reshape(F, 6)
        e_point, e_slot, W_e = system.entry_point, system.entry_slot, system.W_e
        # back-substitution: d_l = H_ll^-1 (-g_l - W_c^T d_c - sum_e W_e^T d_f[slot_e])
        back = system.g_l.clone()
        if Q:
            back += system.W_c.transpose(-1, -2) @ d_c
        back.index_add_(0, e_point, (W_e.transpose(-1, -2) @ d_f[e_slot][..., None])[..., 0])
        d_l = -(H_ll_inv @ back[..., None])[..., 0]
        # the decrease the quadratic model predicts, -g.d + lambda d^T D d (cost sum |r|^2):
        # the gain ratio against it steers the damping
        step_all = torch.cat((d_c, d_f.reshape(-1)))
        gradient = torch.cat((system.g_c, system.g_f.reshape(-1)))
        d_point = system.H_ll.diagonal(dim1=-2, dim2=-1).clamp(min=1e-9)
        self.predicted = float(
            -(gradient * step_all).sum()
            - (system.g_l * d_l).sum()
            + damping * ((diagonal.clamp(min=1e-9) * step_all * step_all)[~held].sum()
                         + (d_point * d_l * d_l).sum())
        )  # fmt: skip
        return d_c, d_f, d_l

    def _held(self, Q: int, F: int) -> Tensor:
        held = torch.zeros(Q + 6 * F, dtype=torch.bool)
        if self.scale_frame is not None:
            held[Q + 6 * int(self.frame_slot[self.scale_frame]) + 5] = True
        return held

    def dense_step(self, recon: Reconstruction, damping: float) -> tuple[Tensor, Tensor, Tensor]:
        """The same step as ``solve`` from the full Jacobian and a dense solve: a reference
        for small problems (tests), never used in the adjustment itself."""
        system = self.linearise(recon)
        Q, F, m = system.Q, system.F, system.H_ll.shape[0]
        # the full normal equations, assembled from the blocks (the Jacobian's products)
        size = Q + 6 * F + 3 * m
        H = torch.zeros(size, size, dtype=F64)
        H[:Q, :Q] = system.H_cc
        H[:Q, Q : Q + 6 * F] = system.H_cf.reshape(Q, 6 * F)
        H[Q : Q + 6 * F, Q : Q + 6 * F] = system.H_ff.permute(0, 2, 1, 3).reshape(6 * F, 6 * F)
        offset = Q + 6 * F
        for p in range(m):
            rows = slice(offset + 3 * p, offset + 3 * p + 3)
            H[rows, rows] = system.H_ll[p]
            H[:Q, rows] = system.W_c[p]
        for e in range(system.W_e.shape[0]):
            p, f = int(system.entry_point[e]), int(system.entry_slot[e])
            H[Q + 6 * f : Q + 6 * f + 6, offset + 3 * p : offset + 3 * p + 3] += system.W_e[e]
        upper = torch.triu(H, 1)
        H = torch.triu(H) + upper.T
        g = torch.cat((system.g_c, system.g_f.reshape(-1), system.g_l.reshape(-1)))
        diagonal = H.diagonal().clone()
        H.diagonal().add_(damping * diagonal.clamp(min=1e-9))
        held = torch.cat((self._held(Q, F), torch.zeros(3 * m, dtype=torch.bool)))
        H[held, :] = 0
        H[:, held] = 0
        H[held, held] = 1
        g[held] = 0
        step = -torch.linalg.solve(H, g)
        return step[:Q], step[Q : Q + 6 * F].reshape(F, 6), step[offset:].reshape(m, 3)

    def apply(self, recon: Reconstruction, step) -> tuple[Reconstruction, Tensor]:
        """The reconstruction moved by a step (a copy), and which intrinsics hit a bound."""
        d_c, d_f, d_l = step
        new = recon.clone()
        clamped = torch.zeros(len(recon.model.param_names), dtype=torch.bool)
        if self.Q:
            new.params, clamped = _clamp_to_bounds(recon.model, recon.params + self.basis @ d_c)
        if self.F:
            frames = self.free_frames
            if self.scale_frame is not None:
                slot = int(self.frame_slot[self.scale_frame])
                d_f = d_f.clone()
                d_f[slot] = self._scale_rotation @ d_f[slot]
            turn = so3_exp(d_f[:, :3])
            new.R[frames] = turn @ recon.R[frames]
            new.t[frames] = (turn @ recon.t[frames][..., None])[..., 0] + d_f[:, 3:]
        if self.free_points.shape[0]:
            points = self.free_points
            b = recon.bearing[points]
            moved = b + (tangent_basis(b) @ d_l[:, :2, None])[..., 0]
            new.bearing[points] = moved / moved.norm(dim=-1, keepdim=True)
            # a point may go to infinity (rho = 0), not past it: beyond, it would flip behind
            new.inverse_depth[points] = (recon.inverse_depth[points] + d_l[:, 2]).clamp(min=0)
        return new, clamped


@dataclass
class BundleResult:
    """What one adjustment did.

    Attributes:
        iterations: Gauss-Newton linearisations.
        initial_cost: robust cost at the start (sum over observations, pixels squared).
        final_cost: robust cost at the end.
        converged: the relative decrease fell below the tolerance (not the iteration cap).
        at_bound: names of the intrinsics held at a bound of the model.
        history: the cost after each accepted step.

    Example:
        >>> BundleResult(iterations=3, initial_cost=10.0, final_cost=0.1, converged=True)
        BundleResult(iterations=3, initial_cost=10.0, final_cost=0.1, converged=True, at_bound=[], history=[])
    """

    iterations: int
    initial_cost: float
    final_cost: float
    converged: bool
    at_bound: list[str] = field(default_factory=list)
    history: list[float] = field(default_factory=list)


def adjust(
    recon: Reconstruction,
    observations: Tensor | None = None,
    *,
    frames_free: Tensor | None = None,
    points_free: Tensor | None = None,
    release: str = "all",
    gauge: tuple[int, int] | None = (0, 1),
    loss: str = "huber",
    scale: float = 1.0,
    iterations: int = 50,
    tolerance: float = 1e-7,
    prior: dict[str, tuple[float, float]] | None = None,
) -> BundleResult:
    """Levenberg-Marquardt bundle adjustment of ``recon`` in place.

    Args:
        recon: the reconstruction (changed in place).
        observations: ``(n,)`` indices of the observations to fit (default all); each must
            belong to a track with a point (any track in ``recon`` has one).
        frames_free: ``(K,)`` bool, the keyframes whose poses move (default all).
        points_free: ``(M,)`` bool, the tracks whose points move (default: every track that
            has an observation among ``observations``).
        release: which intrinsics move (``intrinsics_basis``).
        gauge: ``(first, second)``: the first keyframe's pose is held and the second's
            distance from it (the scale); None when the caller holds enough frames itself.
        loss: ``"huber"``, ``"cauchy"`` or ``"l2"`` (``robust_weights``).
        scale: the robust loss's scale in pixels.
        iterations: at most this many linearisations.
        tolerance: stop when an accepted step lowers the cost by less than this fraction.
        prior: Gaussian priors ``{name: (mean, std)}`` on intrinsics (``neutral_prior``),
            weighed by the residuals' variance at the start.

    Returns:
        A ``BundleResult``.

    Example:
        >>> import torch
        >>> from unicam import Pinhole
        >>> from unicam.calib.geometry import so3_exp
        >>> camera = Pinhole(200.0, 200.0, 160.0, 120.0, size=(320, 240), dtype=torch.float64)
        >>> g = torch.Generator().manual_seed(0)
        >>> X = torch.rand(80, 3, generator=g, dtype=torch.float64) * 4 - 2 + torch.tensor([0, 0, 6.0], dtype=torch.float64)
        >>> R = so3_exp(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.15, 0.0], [0.1, -0.1, 0.05]], dtype=torch.float64))
        >>> t = torch.tensor([[0.0, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.3, 0.4, 0.1]], dtype=torch.float64)
        >>> pixels, _ = camera.project((R[:, None] @ X[None, ..., None])[..., 0] + t[:, None])
        >>> rho = 1 / X.norm(dim=-1)  # every point anchored in keyframe 0 (the identity)
        >>> recon = Reconstruction(Pinhole, (320, 240), torch.tensor([240.0, 240.0, 150.0, 125.0],
        ...     dtype=torch.float64), R, t, X * rho[:, None], rho, torch.zeros(80, dtype=torch.long),
        ...     torch.arange(80).repeat(3), torch.arange(3).repeat_interleave(80), pixels.reshape(-1, 2))
        >>> result = adjust(recon, release="all", loss="l2", iterations=50)
        >>> result.final_cost < 1e-12, [round(v, 6) for v in recon.params.tolist()]
        (True, [200.0, 200.0, 160.0, 120.0])
    """
    if observations is None:
        observations = torch.arange(recon.track.shape[0])
    K, M = recon.R.shape[0], recon.bearing.shape[0]
    if frames_free is None:
        frames_free = torch.ones(K, dtype=torch.bool)
    if points_free is None:
        points_free = torch.zeros(M, dtype=torch.bool)
        points_free[recon.track[observations]] = True
    basis = intrinsics_basis(recon.model, recon.params, release)
    problem = _Problem(recon, observations, frames_free, points_free, basis, gauge, loss, scale)
    if prior:
        problem.set_prior(recon, prior)
    damping = 1e-4
    current = recon.clone()
    start_cost = None
    history = []
    converged = False
    clamped_any = torch.zeros(len(recon.model.param_names), dtype=torch.bool)
    done = 0
    while done < iterations:
        done += 1
        if release == "focal":  # the focal column follows the current focal lengths
            problem.basis = intrinsics_basis(recon.model, current.params, release)
        system = problem.linearise(current)
        if start_cost is None:
            start_cost = system.cost
        accepted = False
        for _ in range(10):
            step = problem.solve(system, damping)
            if step is None:
                damping *= 10
                continue
            candidate, clamped = problem.apply(current, step)
            new_cost = problem.cost(candidate)
            if new_cost < system.cost:
                decrease = (system.cost - new_cost) / max(system.cost, 1e-300)
                # Nielsen's update from the gain ratio: a step the quadratic model predicted
                # well lets the damping fall fast (Gauss-Newton along narrow valleys)
                gain = (system.cost - new_cost) / max(problem.predicted, 1e-300)
                damped = damping > 1e-2  # a short step: its small gain says nothing yet
                damping = max(damping * max(1 / 3, 1 - (2 * min(gain, 1.0) - 1) ** 3), 1e-12)
                current = candidate
                clamped_any |= clamped
                history.append(new_cost)
                accepted = True
                break
            damping = min(damping * 4, 1e10)
        # (a cost at rounding level has nothing left to lower)
        if not accepted or (decrease < tolerance and not damped):
            converged = True
            break
        if new_cost <= 1e-24 * observations.shape[0]:
            converged = True
            break
    for name, value in current.__dict__.items():
        setattr(recon, name, value)
    final = problem.cost(recon)
    at_bound = [
        name
        for name, hit in zip(recon.model.param_names, clamped_any.tolist(), strict=True)
        if hit
        and _at_bound(recon.model, name, float(recon.params[recon.model.param_names.index(name)]))
    ]
    return BundleResult(
        done, start_cost if start_cost is not None else final, final, converged, at_bound, history
    )


def _at_bound(model: type[CameraModel], name: str, value: float) -> bool:
    bound = model.bound(name)
    return any(
        math.isfinite(edge) and abs(value - edge) <= 1e-6 * max(1.0, abs(edge))
        for edge in (bound.low, bound.high)
    )


def intrinsics_covariance(
    recon: Reconstruction,
    observations: Tensor | None = None,
    *,
    release: str = "all",
    gauge: tuple[int, int] = (0, 1),
    loss: str = "huber",
    scale: float = 1.0,
    prior: dict[str, tuple[float, float]] | None = None,
) -> tuple[Tensor, float]:
    """The covariance ``(Q, Q)`` of the released intrinsics (``release``'s basis; for
    ``"all"``, every parameter) from the final normal equations, poses and points
    marginalised, scaled by the residual variance; and that variance (pixels^2 per axis).

    It is ``sigma^2 (J^T W J)^-1`` restricted to the intrinsics: the Schur complement of the
    undamped system onto them, inverted (with the information of ``prior``, if given, added).

    Example:
        >>> import torch
        >>> from unicam import Pinhole
        >>> from unicam.calib.geometry import so3_exp
        >>> camera = Pinhole(200.0, 200.0, 160.0, 120.0, size=(320, 240), dtype=torch.float64)
        >>> g = torch.Generator().manual_seed(0)
        >>> X = torch.rand(80, 3, generator=g, dtype=torch.float64) * 4 - 2 + torch.tensor([0, 0, 6.0], dtype=torch.float64)
        >>> R = so3_exp(torch.tensor([[0.0, 0.0, 0.0], [0.0, 0.15, 0.0], [0.1, -0.1, 0.05]], dtype=torch.float64))
        >>> t = torch.tensor([[0.0, 0.0, 0.0], [-0.5, 0.0, 0.0], [0.3, 0.4, 0.1]], dtype=torch.float64)
        >>> pixels, _ = camera.project((R[:, None] @ X[None, ..., None])[..., 0] + t[:, None])
        >>> rho = 1 / X.norm(dim=-1)  # every point anchored in keyframe 0 (the identity)
        >>> recon = Reconstruction(Pinhole, (320, 240), torch.tensor([240.0, 240.0, 150.0, 125.0],
        ...     dtype=torch.float64), R, t, X * rho[:, None], rho, torch.zeros(80, dtype=torch.long),
        ...     torch.arange(80).repeat(3), torch.arange(3).repeat_interleave(80), pixels.reshape(-1, 2))
        >>> recon.pixel += 0.3 * torch.randn(recon.pixel.shape, generator=g, dtype=torch.float64)
        >>> _ = adjust(recon, release="all", loss="l2")
        >>> covariance, variance = intrinsics_covariance(recon, release="all", loss="l2")
        >>> covariance.shape, 0.03 < variance < 0.15  # 0.3 px per axis: 0.09 px^2
        (torch.Size([4, 4]), True)
    """
    if observations is None:
        observations = torch.arange(recon.track.shape[0])
    K, M = recon.R.shape[0], recon.bearing.shape[0]
    frames_free = torch.ones(K, dtype=torch.bool)
    points_free = torch.zeros(M, dtype=torch.bool)
    points_free[recon.track[observations]] = True
    basis = intrinsics_basis(recon.model, recon.params, release)
    problem = _Problem(recon, observations, frames_free, points_free, basis, gauge, loss, scale)
    if prior:
        problem.set_prior(recon, prior)
    system = problem.linearise(recon)
    Q = system.Q
    # the reduced system with no damping: solve for the intrinsics' block of its inverse
    r, valid = recon.residuals(observations)
    norm = r.norm(dim=-1)
    _, w = robust_weights(norm, loss, scale)
    used = int(valid.sum())
    unknowns = Q + 6 * system.F + 3 * system.H_ll.shape[0] - 7
    dof = max(2 * used - unknowns, 1)
    variance = float((w * norm * norm)[valid].sum()) / dof
    S, _ = _reduce(system, torch.linalg.pinv(system.H_ll, hermitian=True), dense=False)
    held = problem._held(Q, system.F)
    keep = ~held
    S = S[keep][:, keep]
    # Schur complement onto the intrinsics: S_cc - S_cf S_ff^-1 S_fc
    S_cc, S_cf, S_ff = S[:Q, :Q], S[:Q, Q:], S[Q:, Q:]
    L, info = torch.linalg.cholesky_ex(S_ff)
    if int(info) != 0:
        S_ff = S_ff + 1e-9 * torch.eye(S_ff.shape[0], dtype=F64) * S_ff.diagonal().mean()
        L = torch.linalg.cholesky(S_ff)
    marginal = S_cc - S_cf @ torch.cholesky_solve(S_cf.T, L)
    covariance = torch.linalg.pinv(marginal, hermitian=True) * variance
    return covariance, variance


#: Use the dense product for the reduction while it costs less than this many times the
#: flops of the pairwise blocks (a matrix product runs that much faster than a batch of
#: 6 x 3 products on a CPU).
DENSE_ADVANTAGE = 24.0


def _reduce(system: _System, H_ll_inv: Tensor, damping: Tensor | None = None, dense=None):
    """The reduced camera system ``(S, rhs)`` over (intrinsics, free frames): the points
    eliminated with ``H_ll_inv`` (their blocks' inverses), ``damping`` added to the camera
    side's diagonal first. ``S d = -rhs`` is the camera side's step.

    Two ways to the same matrix: the coupling of every point to the camera side, scaled by
    a square root of its block's inverse, as one dense ``(Q + 6 F, 3 m)`` matrix ``Z`` and
    ``S -= Z Z^T`` (a single matrix product, best while the keyframes are few); or a 6 x 6
    block for every pair of a point's observations (``sum n_i^2`` blocks, best when they
    are many). ``dense`` forces one (None: the cheaper)."""
    Q, F = system.Q, system.F
    m = system.H_ll.shape[0]
    size = Q + 6 * F
    S = torch.zeros(size, size, dtype=F64)
    S[:Q, :Q] = system.H_cc
    S[:Q, Q:] = system.H_cf.reshape(Q, F * 6)
    S[Q:, :Q] = S[:Q, Q:].T
    S[Q:, Q:] = system.H_ff.permute(0, 2, 1, 3).reshape(F * 6, F * 6)
    if damping is not None:
        S.diagonal().add_(damping)
    rhs = torch.cat((system.g_c, system.g_f.reshape(-1)))
    e_point, e_slot, W_e = system.entry_point, system.entry_slot, system.W_e
    pairs = system.pair_first.shape[0]
    if dense is None:
        dense = size * size * 3 * m <= DENSE_ADVANTAGE * 216 * max(pairs, 1)
    if dense:
        # H_ll^-1 = R R^T with R = (lower Cholesky factor of H_ll^-1): Z = [W_c; W_e] R
        R = torch.linalg.cholesky(H_ll_inv)
        Z = torch.zeros(size, m, 3, dtype=F64)
        if Q:
            Z[:Q] = (system.W_c @ R).permute(1, 0, 2)
        rows = Q + 6 * e_slot[:, None] + torch.arange(6)
        Z[rows, e_point[:, None]] = W_e @ R[e_point]
        Z = Z.reshape(size, 3 * m)
        S -= Z @ Z.T
        g = (R.transpose(-1, -2) @ system.g_l[..., None]).reshape(3 * m)
        rhs -= Z @ g
        return S, rhs
    Y_e = W_e @ H_ll_inv[e_point]  # (E, 6, 3)
    Y_c = system.W_c @ H_ll_inv  # (m, Q, 3)
    # frames x frames: a 6 x 6 block for every ordered pair of one point's entries
    reduced = torch.zeros(F * F, 36, dtype=F64)
    first, second = system.pair_first, system.pair_second
    chunk = 1 << 17
    for start in range(0, first.shape[0], chunk):
        f, s = first[start : start + chunk], second[start : start + chunk]
        blocks = Y_e[f] @ W_e[s].transpose(-1, -2)
        reduced.index_add_(0, e_slot[f] * F + e_slot[s], blocks.reshape(-1, 36))
    S[Q:, Q:] -= reduced.reshape(F, F, 6, 6).permute(0, 2, 1, 3).reshape(F * 6, F * 6)
    if Q:
        S[:Q, :Q] -= (Y_c @ system.W_c.transpose(-1, -2)).sum(0)
        cf = torch.zeros(F, Q * 6, dtype=F64)
        cf.index_add_(0, e_slot, (Y_c[e_point] @ W_e.transpose(-1, -2)).reshape(-1, Q * 6))
        cf = cf.reshape(F, Q, 6).permute(1, 0, 2).reshape(Q, F * 6)
        S[:Q, Q:] -= cf
        S[Q:, :Q] -= cf.T
        rhs[:Q] -= (Y_c @ system.g_l[..., None])[..., 0].sum(0)
    reduced_g = torch.zeros(F, 6, dtype=F64)
    reduced_g.index_add_(0, e_slot, (Y_e @ system.g_l[e_point][..., None])[..., 0])
    rhs[Q:] -= reduced_g.reshape(-1)
    return S, rhs
