"""The calibration pipeline: tracks, a focal sweep, incremental reconstruction, bundle adjustment.

``calibrate(frames, model)`` takes a video (frames or a path) and returns the camera and a
report. The steps:

1. **Tracks** (``unicam.calib.tracks``): corners, KLT, re-alignment at keyframes.
2. **Refusals before any geometry**: too few frames, too little texture (few corners), static
   frames (the tracks do not move).
3. **Focal sweep**: the start is the image size alone (``fx = fy = (W + H) / 2``, the centre,
   neutral shape parameters), which can be 2x off. Over a window of the first keyframes, a
   reconstruction (essential matrix on rays, triangulation, PnP, bundle adjustment of poses
   and points) is made for each focal length on a log grid, and the one that reprojects best
   is refined: the incremental stage starts inside the basin.
4. **Incremental reconstruction**: each further keyframe is registered by PnP on rays,
   new tracks are triangulated, a local bundle adjustment (the last few keyframes, the
   intrinsics held) keeps it consistent, and a full adjustment releases the intrinsics
   step by step as the reconstruction grows (focal lengths, then the linear part, then all).
5. **Refusal** when the keyframes never rotate much (pure translation, forward motion: the
   intrinsics are not observable from it).
6. **Final bundle adjustment** in stages, outliers above a few sigma removed and re-solved.
7. **Uncertainty**: the intrinsics' covariance from the final normal equations, each
   parameter's standard deviation, the predicted mapping error (1 sigma) of the result and
   the parameters whose uncertainty moves pixels most (named as poorly constrained). A
   result too uncertain to use is refused.
8. **Degeneracy check**: a result is flagged as unreliable (``CalibrationReport.reliable``,
   with its ``warnings``) when the tracks show too little motion parallax (a camera that
   hardly translates, measured from the tracks with no model: the calibration can trade the
   points' depths for the intrinsics and land in a false minimum its residual and covariance
   do not see), when few keyframes or tracks made it into the reconstruction, or when the
   predicted mapping error is large.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..base import CameraModel
from .bundle import Reconstruction, adjust, intrinsics_covariance, neutral_prior
from .geometry import (
    angle_between,
    epipolar_angle,
    essential_ransac,
    pnp_ransac,
    relative_pose,
    rotation_angle,
    skew,
    triangulate,
)
from .tracks import TrackerOptions, Tracks, track

__all__ = [
    "Calibration",
    "CalibrationOptions",
    "CalibrationRefused",
    "CalibrationReport",
    "NoRotation",
    "PoorlyConstrained",
    "ReconstructionFailed",
    "StaticFrames",
    "TooFewFrames",
    "TooLittleTexture",
    "calibrate",
    "calibrate_tracks",
    "mapping_jacobian",
    "size_guess",
]

F64 = torch.float64


# ------------------------------------------------------------------------------------------------
# refusals


class CalibrationRefused(ValueError):
    """The frames do not determine the camera; the message says why. Subclasses name the
    cause; ``reason`` is a short code of it (for scripts and report files).

    Example:
        >>> import numpy as np
        >>> blank = np.full((5, 48, 64), 128, np.uint8)
        >>> try:
        ...     calibrate(blank, "ucm")
        ... except CalibrationRefused as error:
        ...     print(type(error).__name__, error.reason)
        TooFewFrames too_few_frames
    """

    reason = "refused"


class TooFewFrames(CalibrationRefused):
    """Fewer frames than a calibration needs.

    Example:
        >>> TooFewFrames.reason, issubclass(TooFewFrames, CalibrationRefused)
        ('too_few_frames', True)
    """

    reason = "too_few_frames"


class TooLittleTexture(CalibrationRefused):
    """Too few corners to track: a blank wall, a dark or out-of-focus video.

    Example:
        >>> TooLittleTexture.reason, issubclass(TooLittleTexture, CalibrationRefused)
        ('too_little_texture', True)
    """

    reason = "too_little_texture"


class StaticFrames(CalibrationRefused):
    """The camera (or the scene in view) does not move enough between frames.

    Example:
        >>> StaticFrames.reason, issubclass(StaticFrames, CalibrationRefused)
        ('static', True)
    """

    reason = "static"


class NoRotation(CalibrationRefused):
    """The camera translates without turning (forward or sideways motion): such motion does
    not determine the focal length (a critical motion sequence).

    Example:
        >>> NoRotation.reason, issubclass(NoRotation, CalibrationRefused)
        ('no_rotation', True)
    """

    reason = "no_rotation"


class PoorlyConstrained(CalibrationRefused):
    """The result's predicted mapping error is too large to be of use.

    Example:
        >>> PoorlyConstrained.reason, issubclass(PoorlyConstrained, CalibrationRefused)
        ('poorly_constrained', True)
    """

    reason = "poorly_constrained"


class ReconstructionFailed(CalibrationRefused):
    """No consistent reconstruction could be started or grown from the tracks.

    Example:
        >>> ReconstructionFailed.reason, issubclass(ReconstructionFailed, CalibrationRefused)
        ('reconstruction_failed', True)
    """

    reason = "reconstruction_failed"


# ------------------------------------------------------------------------------------------------
# options and results


@dataclass
class CalibrationOptions:
    """How ``calibrate`` works; the defaults suit video of a textured scene.

    Attributes:
        tracker: options of the point tracker.
        min_frames: refuse fewer frames than this.
        min_corners: refuse when the first keyframe has fewer corners than this.
        min_keyframes: refuse when the tracks move so little that fewer keyframes come out.
        min_rotation: refuse when no two keyframes are rotated more than this, degrees.
        max_uncertainty: refuse when the predicted mapping error (1 sigma) exceeds this,
            pixels (None: never).
        flag_uncertainty: name a parameter as poorly constrained when its own 1-sigma
            uncertainty (the others following it) moves pixels by more than this; a result
            whose predicted mapping error exceeds it is flagged as unreliable.
        min_parallax_ratio: flag the result as unreliable when the tracks' motion parallax
            is less than this many times the tracking noise (a camera that hardly
            translates: ``CalibrationReport.parallax``).
        min_registered_fraction: flag it when fewer than this fraction of the keyframes
            could be reconstructed.
        min_reliable_tracks: flag it when fewer tracks than this are in the final adjustment.
        sweep: relative focal lengths tried by the focal sweep (times the size guess).
        sweep_pairs: keyframe pairs the focal sweep fits two-view geometry to.
        sweep_candidates: the best local minima of the sweep from which the first keyframes
            are reconstructed (the best reconstruction is kept).
        sweep_keyframes: the first reconstruction starts from a pair among this many
            keyframes.
        window: keyframes a local adjustment moves during the incremental stage.
        loss: robust loss of bundle adjustment (``"huber"`` or ``"cauchy"``).
        loss_scale: its scale, pixels.
        outlier_sigma: observations farther than this many sigmas are removed at the end.
        shape_prior: the width of the weak priors that hold the shape parameters near
            neutral along directions the data leave open (``bundle.neutral_prior``; None: no
            prior). A parameter they decide is reported as ``set_by_prior``.
        min_parallax: the least angle between a track's rays that triangulates it, degrees.
        iterations: Levenberg-Marquardt iterations per final stage.
        seed: for RANSAC's sampling.
        threads: torch's intra-op threads while calibrating (None: leave as set). The work is
            many small batched operations, which one thread runs fastest on a shared or
            small machine.

    Example:
        >>> options = CalibrationOptions(max_uncertainty=0.2, min_rotation=5.0)
        >>> options.loss, options.tracker.refine
        ('huber', True)
    """

    tracker: TrackerOptions = field(default_factory=TrackerOptions)
    min_frames: int = 10
    min_corners: int = 30
    min_keyframes: int = 6
    min_rotation: float = 3.0
    max_uncertainty: float | None = 0.5
    flag_uncertainty: float = 0.1
    min_parallax_ratio: float = 2.5
    min_registered_fraction: float = 0.5
    min_reliable_tracks: int = 100
    sweep: tuple[float, ...] = tuple(2.0 ** (k / 8) for k in range(-14, 11))
    sweep_pairs: int = 8
    sweep_candidates: int = 1
    sweep_keyframes: int = 8
    window: int = 6
    loss: str = "huber"
    loss_scale: float = 1.0
    outlier_sigma: float = 3.5
    shape_prior: float | None = 0.1
    min_parallax: float = 1.0
    iterations: int = 100
    seed: int = 0
    threads: int | None = 1


@dataclass
class CalibrationReport:
    """What ``calibrate`` found and how sure it is: ``report.json`` (``to_dict``).

    Attributes:
        model: the model's registry name.
        size: ``(width, height)`` of the frames.
        params: the calibrated parameters by name.
        start: the size guess the calibration started from.
        std: each parameter's standard deviation (from the final normal equations).
        correlation: the parameters' correlation matrix (rows and columns as ``params``).
        predicted_mapping_error: the mapping error (pixels) a 1-sigma error of the
            intrinsics would cause: the RMS over samples of their covariance.
        parameter_mapping_error: per parameter, the mapping error of its own 1-sigma
            uncertainty (the others following by their correlation).
        poorly_constrained: parameters whose ``parameter_mapping_error`` exceeds the
            flag threshold.
        set_by_prior: shape parameters the frames leave (nearly) undetermined, whose value
            the weak prior towards neutral set (their posterior standard deviation is more
            than half the prior's): harmless to the mapping if not also poorly constrained,
            but not to be read as measured.
        reprojection_rms: RMS reprojection error of the tracks' observations used, pixels.
        reprojection_median: their median.
        frames: frames read.
        keyframes: keyframes reconstructed (of ``keyframes_tracked``).
        keyframes_tracked: keyframes the tracker made.
        tracks: tracks in the final adjustment.
        observations: observations in it.
        outliers: observations removed as outliers.
        max_rotation: the largest rotation between two keyframes, degrees.
        focal_sweep: ``[relative focal, cost]`` of each focal length tried.
        stages: per adjustment stage, what it moved and the result.
        seconds: time taken in all, and ``timings`` by step.
        timings: seconds per step (tracking, sweep, incremental, final, uncertainty).
        tracker: the tracker's counts (cuts by kind, corners detected).
        parallax: the motion parallax the tracks show, pixels, with no camera model: how far
            tracks move from what their neighbours' motion predicts between keyframes 8
            apart (90th percentile; a pure rotation shows none, only the noise).
        parallax_noise: the same between consecutive keyframes (median): the noise floor.
        reliable: False when the frames cannot constrain the camera whatever the residual
            says (``warnings`` names why): too little parallax, few keyframes reconstructed,
            few tracks, or a large predicted mapping error.
        warnings: one line per reason the result is flagged.

    Example:
        ``calibrate``'s example makes one: ``result.report.summary()`` prints it,
        ``result.report.to_dict()`` is the ``report.json`` that ``unicam calibrate`` writes.

        >>> tuple(sorted(CalibrationReport.__dataclass_fields__)[:4])
        ('at_bound', 'correlation', 'focal_sweep', 'frames')
    """

    model: str
    size: tuple[int, int]
    params: dict[str, float]
    start: dict[str, float]
    std: dict[str, float]
    correlation: list[list[float]]
    predicted_mapping_error: float
    parameter_mapping_error: dict[str, float]
    poorly_constrained: list[str]
    set_by_prior: list[str]
    at_bound: list[str]
    reprojection_rms: float
    reprojection_median: float
    frames: int
    keyframes: int
    keyframes_tracked: int
    tracks: int
    observations: int
    outliers: int
    max_rotation: float
    focal_sweep: list[list[float]]
    stages: list[dict]
    seconds: float
    timings: dict[str, float]
    tracker: dict
    parallax: float
    parallax_noise: float
    reliable: bool
    warnings: list[str]

    def to_dict(self) -> dict:
        """The report as plain JSON-ready values."""
        result = asdict(self)
        result["size"] = list(self.size)
        return result

    def summary(self) -> str:
        """A few lines for a console."""
        lines = [
            f"{self.model} {self.size[0]} x {self.size[1]}: "
            + ", ".join(
                f"{name} {value:.6g} +- {self.std[name]:.2g}" for name, value in self.params.items()
            ),
            f"reprojection error {self.reprojection_rms:.3f} px RMS (median "
            f"{self.reprojection_median:.3f}) over {self.observations} observations of "
            f"{self.tracks} tracks in {self.keyframes} keyframes of {self.frames} frames",
            f"predicted mapping error (1 sigma) {self.predicted_mapping_error:.3f} px; largest "
            f"rotation between keyframes {self.max_rotation:.1f} deg; {self.seconds:.1f} s",
        ]
        if self.poorly_constrained:
            lines.append(
                "poorly constrained: "
                + ", ".join(
                    f"{n} ({self.parameter_mapping_error[n]:.2f} px at 1 sigma)"
                    for n in self.poorly_constrained
                )
            )
        if self.set_by_prior:
            lines.append(
                "not determined by the frames (held near neutral by the prior, the mapping "
                "unaffected): " + ", ".join(self.set_by_prior)
            )
        if self.at_bound:
            lines.append("held at a bound of the model: " + ", ".join(self.at_bound))
        lines.append(
            f"parallax {self.parallax:.3f} px against tracking noise {self.parallax_noise:.3f} px"
        )
        if not self.reliable:
            lines.append("UNRELIABLE: the frames may not constrain this camera:")
            lines += [f"  - {warning}" for warning in self.warnings]
        return "\n".join(lines)


@dataclass
class Calibration:
    """The result of ``calibrate``.

    Attributes:
        camera: the calibrated camera (float64, carrying the frames' size).
        report: the ``CalibrationReport``.
        tracks: the tracks it was computed from.
        reconstruction: the final keyframe poses, points and observations.
        used: ``(N,)`` bool, the tracks' observations in the final adjustment (the others
            were outliers or never reconstructed).
        residuals: ``(N, 2)`` the final reprojection errors of every observation (NaN where
            not reconstructed).

    Example:
        ``calibrate``'s example returns one; ``unicam.calib.figure.draw(result)`` pictures
        its tracks and residuals.

        >>> list(Calibration.__dataclass_fields__)
        ['camera', 'report', 'tracks', 'reconstruction', 'used', 'residuals']
    """

    camera: CameraModel
    report: CalibrationReport
    tracks: Tracks
    reconstruction: Reconstruction
    used: np.ndarray
    residuals: np.ndarray


def size_guess(model: type[CameraModel], size: Sequence[int]) -> CameraModel:
    """The camera assumed before calibration: ``fx = fy = (W + H) / 2``, the principal point at
    the image centre, neutral shape parameters (``CameraModel.default_extra``).

    Example:
        >>> from unicam import DS
        >>> size_guess(DS, (752, 480))
        DS(fx=616, fy=616, cx=375.5, cy=239.5, xi=0, alpha=0.5, size=(752, 480), dtype=torch.float64)
    """
    width, height = size
    focal = (width + height) / 2
    values = (focal, focal, (width - 1) / 2, (height - 1) / 2, *model.default_extra())
    return model.from_params(torch.tensor(values, dtype=F64), (width, height))


# ------------------------------------------------------------------------------------------------
# the reconstruction state


class _State:
    """The tracks as a reconstruction being grown: which keyframes are registered, which
    tracks triangulated, which observations kept."""

    def __init__(self, tracks: Tracks, camera: CameraModel, generator: torch.Generator) -> None:
        K = len(tracks.keyframes)
        T = tracks.count
        self.tracks = tracks
        eye = torch.eye(3, dtype=F64)
        self.recon = Reconstruction(
            model=type(camera),
            size=tracks.size,
            params=camera.params.detach().to(F64).clone(),
            R=eye.repeat(K, 1, 1),
            t=torch.zeros(K, 3, dtype=F64),
            bearing=torch.tensor([0.0, 0.0, 1.0], dtype=F64).repeat(T, 1),
            inverse_depth=torch.zeros(T, dtype=F64),
            anchor=torch.zeros(T, dtype=torch.long),
            track=torch.from_numpy(tracks.track),
            frame=torch.from_numpy(tracks.keyframe),
            pixel=torch.from_numpy(tracks.pixel).to(F64),
        )
        self.registered = torch.zeros(K, dtype=torch.bool)
        self.order: list[int] = []  # keyframes in the order they were registered
        self.triangulated = torch.zeros(T, dtype=torch.bool)
        self.inlier = torch.ones(tracks.track.shape[0], dtype=torch.bool)
        self.generator = generator
        self.gauge: tuple[int, int] = (0, 1)
        #: pixels: RANSAC's inlier threshold (and a quarter of the reprojection error that
        #: still triangulates), loose at first while the intrinsics are a guess, and the
        #: value it tightens to
        self.threshold = 1.0
        self.base_threshold = 1.0
        self.min_parallax = 1.0
        # observations of each keyframe and of each track
        frame = self.recon.frame
        self.by_frame = [torch.nonzero(frame == k)[:, 0] for k in range(K)]
        order = torch.argsort(self.recon.track, stable=True)
        counts = torch.bincount(self.recon.track, minlength=T)
        self.track_obs = torch.split(order, counts.tolist())

    @property
    def camera(self) -> CameraModel:
        return self.recon.camera()

    def usable(self) -> Tensor:
        """Observations a full adjustment fits: kept, of a triangulated track, in a
        registered keyframe."""
        r = self.recon
        return torch.nonzero(self.inlier & self.triangulated[r.track] & self.registered[r.frame])[
            :, 0
        ]

    def rays(self, observations: Tensor) -> tuple[Tensor, Tensor]:
        return self.camera.unproject(self.recon.pixel[observations])

    def world_points(self, tracks: Tensor) -> tuple[Tensor, Tensor]:
        """World points of triangulated tracks ``(n, 3)`` and which are finite (not at
        infinity)."""
        r = self.recon
        a = r.anchor[tracks]
        rho = r.inverse_depth[tracks]
        finite = rho > 1e-6
        X_a = r.bearing[tracks] / torch.where(finite, rho, 1.0)[:, None]
        X_w = (r.R[a].transpose(-1, -2) @ (X_a - r.t[a])[..., None])[..., 0]
        return X_w, finite

    # ------------------------------------------------------------------------------------------

    def triangulate(self, candidates: Tensor, min_parallax: float, max_error: float) -> int:
        """Triangulate the ``candidates`` (track indices, not yet triangulated) seen in at least
        two registered keyframes with enough parallax; returns how many were added."""
        r = self.recon
        chosen, obs_lists = [], []
        for i in candidates.tolist():
            obs = self.track_obs[i]
            obs = obs[self.registered[r.frame[obs]] & self.inlier[obs]]
            if obs.shape[0] >= 2:
                chosen.append(i)
                obs_lists.append(obs)
        if not chosen:
            return 0
        length = max(o.shape[0] for o in obs_lists)
        index = torch.zeros(len(chosen), length, dtype=torch.long)
        weight = torch.zeros(len(chosen), length, dtype=F64)
        for row, obs in enumerate(obs_lists):
            index[row, : obs.shape[0]] = obs
            weight[row, : obs.shape[0]] = 1
        rays, valid = self.rays(index.reshape(-1))
        rays, valid = rays.reshape(*index.shape, 3), valid.reshape(index.shape)
        weight = weight * valid.to(F64)
        k = r.frame[index]
        directions = (r.R[k].transpose(-1, -2) @ rays[..., None])[..., 0]
        centres = -(r.R[k].transpose(-1, -2) @ r.t[k][..., None])[..., 0]
        points, parallax = triangulate(directions, centres, weight)
        tracks = torch.tensor(chosen)
        # anchor in the first registered keyframe that sees it: its ray, the point's range
        first = index[:, 0]
        anchor = r.frame[first]
        X_a = (r.R[anchor] @ points[..., None])[..., 0] + r.t[anchor]
        bearing = rays[:, 0]
        in_front = (X_a * bearing).sum(-1) > 0
        rho = 1 / X_a.norm(dim=-1).clamp(min=1e-9)
        ok = (parallax >= math.radians(min_parallax)) & in_front & (weight.sum(-1) >= 2)
        ok &= valid[:, 0]
        if not bool(ok.any()):
            return 0
        tracks, anchor, bearing, rho, index, weight = (
            tracks[ok],
            anchor[ok],
            bearing[ok],
            rho[ok],
            index[ok],
            weight[ok],
        )
        r.anchor[tracks] = anchor
        r.bearing[tracks] = bearing
        r.inverse_depth[tracks] = rho
        # keep only points that reproject well in every view that sees them
        flat = index.reshape(-1)
        residual, projected = r.residuals(flat)
        error = residual.norm(dim=-1).reshape(index.shape)
        good = ((error <= max_error) & projected.reshape(index.shape)) | (weight == 0)
        accepted = good.all(-1)
        self.triangulated[tracks[accepted]] = True
        return int(accepted.sum())

    def register(self, k: int) -> bool:
        """Register keyframe ``k`` by PnP on rays against the triangulated points."""
        r = self.recon
        obs = self.by_frame[k]
        obs = obs[self.triangulated[r.track[obs]] & self.inlier[obs]]
        if obs.shape[0] < 12:
            return False
        rays, valid = self.rays(obs)
        X, finite = self.world_points(r.track[obs])
        keep = valid & finite
        if int(keep.sum()) < 12:
            return False
        focal = float(r.params[:2].mean())
        R, t, inliers = pnp_ransac(
            rays[keep], X[keep], self.threshold / focal, generator=self.generator
        )
        if int(inliers.sum()) < 12:
            return False
        r.R[k], r.t[k] = R, t
        self.registered[k] = True
        self.order.append(k)
        # (refined in pixels by the local adjustment that follows)
        return True

    def max_rotation(self) -> float:
        R = self.recon.R[self.registered]
        if R.shape[0] < 2:
            return 0.0
        relative = R[:, None] @ R[None].transpose(-1, -2)
        return math.degrees(float(rotation_angle(relative).max()))


# ------------------------------------------------------------------------------------------------
# the steps


def _common(state: _State, a: int, b: int) -> tuple[Tensor, Tensor]:
    """Observations ``(n,)`` in keyframes ``a`` and ``b`` of the same tracks, in pairs."""
    r = state.recon
    oa, ob = state.by_frame[a], state.by_frame[b]
    ta, tb = r.track[oa], r.track[ob]
    common, ia, ib = np.intersect1d(ta.numpy(), tb.numpy(), return_indices=True)
    return oa[torch.from_numpy(ia)], ob[torch.from_numpy(ib)]


def _two_view(state: _State, a: int, b: int) -> int:
    """Start the reconstruction from keyframes ``a`` (the origin) and ``b`` (at unit distance);
    returns how many points it triangulated with parallax (0 if it failed)."""
    r = state.recon
    threshold_px = state.threshold
    oa, ob = _common(state, a, b)
    if oa.shape[0] < 20:
        return 0
    ra, va = state.rays(oa)
    rb, vb = state.rays(ob)
    ok = va & vb
    if int(ok.sum()) < 20:
        return 0
    focal = float(r.params[:2].mean())
    E, inliers = essential_ransac(ra[ok], rb[ok], threshold_px / focal, generator=state.generator)
    if int(inliers.sum()) < 15:
        return 0
    R, t, _ = relative_pose(E, ra[ok][inliers], rb[ok][inliers])
    r.R[a], r.t[a] = torch.eye(3, dtype=F64), torch.zeros(3, dtype=F64)
    r.R[b], r.t[b] = R, t
    state.registered[:] = False
    state.registered[a] = state.registered[b] = True
    state.order = [a, b]
    state.gauge = (a, b)
    state.triangulated[:] = False
    tracks = r.track[oa[ok][inliers]]
    if state.triangulate(tracks, state.min_parallax, math.inf) < 15:
        return 0
    # a two-view adjustment before judging the points: with the guessed intrinsics the
    # essential matrix's pose is only roughly right
    adjust(r, state.usable(), release="none", gauge=(a, b), iterations=10)
    usable = state.usable()
    residual, valid = r.residuals(usable)
    bad = ~valid | (residual.norm(dim=-1) > 4 * threshold_px)
    state.triangulated[r.track[usable[bad]]] = False
    count = int(state.triangulated.sum())
    return count if count >= 15 else 0


def _start(state: _State, window: int) -> int:
    """The best two-view start among keyframe 0 and each of the next ``window - 1``: the one
    that triangulates the most points with parallax. Returns the other keyframe (0: none)."""
    best, best_count = 0, 0
    for b in range(1, window):
        count = _two_view(state, 0, b)
        if count > best_count:
            best, best_count = b, count
    if best:
        _two_view(state, 0, best)
    return best


def _grow(
    state: _State,
    keyframes: Sequence[int],
    options: CalibrationOptions,
    release_schedule: Callable[[int], str] | None,
    log: Callable[[str], None],
    stages: list[dict] | None = None,
) -> None:
    """Register ``keyframes`` in order, triangulating and adjusting locally as it goes; a
    full adjustment with the intrinsics released by ``release_schedule(registered)`` runs
    each time the reconstruction has grown by half (never, if None)."""
    r = state.recon
    next_full = max(6, int(1.5 * len(state.order)))
    pending = [k for k in keyframes if not bool(state.registered[k])]
    failures = 0
    while pending:
        k = pending.pop(0)
        if not state.register(k):
            failures += 1
            continue
        candidates = torch.nonzero(~state.triangulated)[:, 0]
        seen = torch.zeros_like(state.triangulated)
        seen[r.track[state.by_frame[k]]] = True
        state.triangulate(candidates[seen[candidates]], options.min_parallax, 4 * state.threshold)
        # local adjustment: the last keyframes and every point they see
        window = state.order[-options.window :]
        frames = torch.zeros(r.R.shape[0], dtype=torch.bool)
        frames[window] = True
        usable = state.usable()
        in_window = frames[r.frame[usable]]
        points = torch.zeros(r.bearing.shape[0], dtype=torch.bool)
        points[r.track[usable[in_window]]] = True
        observations = usable[points[r.track[usable]]]
        adjust(
            r, observations, frames_free=frames, points_free=points, release="none",
            gauge=state.gauge, loss=options.loss, scale=options.loss_scale, iterations=5,
        )  # fmt: skip
        if release_schedule is not None and len(state.order) >= next_full:
            release = release_schedule(len(state.order))
            result = adjust(
                r, state.usable(), release=release, gauge=state.gauge, loss=options.loss,
                scale=options.loss_scale, iterations=25, prior=_prior(r.model, options),
            )  # fmt: skip
            _tighten(state)
            _retriangulate(state, options)
            if stages is not None:
                stages.append(_stage(f"grow {len(state.order)} {release}", result, state))
            log(
                f"  {len(state.order)} keyframes: full adjustment ({release}), "
                f"fx {float(r.params[0]):.2f}, rms {_rms(state):.3f} px"
            )
            next_full = max(next_full + 1, int(1.5 * len(state.order)))
    if failures:
        log(f"  {failures} keyframes could not be registered")


def _retriangulate(state: _State, options: CalibrationOptions) -> None:
    candidates = torch.nonzero(~state.triangulated)[:, 0]
    if candidates.numel():
        state.triangulate(candidates, options.min_parallax, 4 * state.threshold)


def _tighten(state: _State) -> None:
    """Follow the thresholds down as the intrinsics improve: 3 robust sigmas of the current
    reprojection error, but never below the base."""
    residual, valid = state.recon.residuals(state.usable())
    norm = residual.norm(dim=-1)[valid]
    if norm.numel():
        sigma = float(norm.median()) / math.sqrt(2 * math.log(2))
        state.threshold = min(state.threshold, max(state.base_threshold, 3 * sigma))


def _rms(state: _State, observations: Tensor | None = None) -> float:
    observations = state.usable() if observations is None else observations
    residual, valid = state.recon.residuals(observations)
    norm = residual.norm(dim=-1)[valid]
    return float(torch.sqrt((norm * norm).mean())) if norm.numel() else math.nan


def _stage(name: str, result, state: _State) -> dict:
    return {
        "stage": name,
        "iterations": result.iterations,
        "converged": result.converged,
        "cost": result.final_cost,
        "rms": _rms(state),
        "params": state.recon.params.tolist(),
    }


def _sweep_pairs(tracks: Tracks, count: int, min_common: int = 30) -> list[tuple[int, int]]:
    """Up to ``count`` keyframe pairs spread over the sequence, each as far apart as the
    tracks allow (at least ``min_common`` shared): the wider the rotation between two views,
    the more their epipolar geometry says about the focal length."""
    K = len(tracks.keyframes)
    members = [np.unique(tracks.track[tracks.keyframe == k]) for k in range(K)]
    pairs = []
    for i in np.unique(np.linspace(0, K - 2, count).round().astype(int)).tolist():
        far = None
        for j in range(i + 1, K):
            if np.intersect1d(members[i], members[j], assume_unique=True).size >= min_common:
                far = j
        if far is not None:
            pairs.append((i, far))
    return pairs


def _rays_and_resolution(camera: CameraModel, pixels: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Rays ``(n, 3)``, their validity and how many radians a pixel turns them there ``(n,)``
    (central differences half a pixel either way in u and v, averaged)."""
    rays, valid = camera.unproject(pixels)
    offsets = pixels.new_tensor([[0.5, 0.0], [-0.5, 0.0], [0.0, 0.5], [0.0, -0.5]])
    around, ok = camera.unproject(pixels[:, None, :] + offsets)
    du = angle_between(around[:, 0], around[:, 1])
    dv = angle_between(around[:, 2], around[:, 3])
    return rays, valid & ok.all(-1), 0.5 * (du + dv)


def _epipolar_cost(
    model: type[CameraModel],
    params: Tensor,
    size: tuple[int, int],
    pairs: list[tuple[Tensor, Tensor]],
    threshold_px: float,
    seed: int,
) -> float:
    """How badly a camera's rays fit rigid two-view geometry: for each pair of keyframes the
    robust (truncated at 3 thresholds) mean squared distance of the rays to their epipolar
    planes after an essential-matrix RANSAC, in pixels; the median over the pairs."""
    camera = model.from_params(params, size, check=False)
    focal = float(params[:2].mean())
    costs = []
    for pixels_a, pixels_b in pairs:
        # the rays and how many radians a pixel turns them: the epipolar distances in pixels
        # (an angle times the focal length would reward tiny focal lengths, at which every
        # ray crowds into one direction and any geometry fits)
        ra, va, sa = _rays_and_resolution(camera, pixels_a)
        rb, vb, sb = _rays_and_resolution(camera, pixels_b)
        ok = va & vb
        if int(ok.sum()) < 8:
            costs.append(9 * threshold_px**2)
            continue
        radians_per_pixel = 0.5 * (sa[ok] + sb[ok])
        generator = torch.Generator().manual_seed(seed)
        E, _ = essential_ransac(
            ra[ok], rb[ok], threshold_px / focal, generator=generator, hypotheses=256
        )
        distance = epipolar_angle(E, ra[ok], rb[ok]) / radians_per_pixel.clamp(min=1e-12)
        costs.append(float(distance.clamp(max=3 * threshold_px).pow(2).mean()))
    return float(np.median(costs))


def _focal_sweep(
    tracks: Tracks, guess: CameraModel, options: CalibrationOptions, threshold_px: float
) -> tuple[list[float], list[list[float]]]:
    """Focal lengths (factors on the guess's) whose rays best fit two-view geometry over
    wide keyframe pairs: the best local minima of a coarse log grid, each refined on a finer
    one; and every ``[factor, cost]`` tried."""
    model = type(guess)
    pairs = []
    for a, b in _sweep_pairs(tracks, options.sweep_pairs):
        ta, tb = tracks.track[tracks.keyframe == a], tracks.track[tracks.keyframe == b]
        _, ia, ib = np.intersect1d(ta, tb, return_indices=True)
        pa = torch.from_numpy(tracks.pixel[tracks.keyframe == a][ia])
        pb = torch.from_numpy(tracks.pixel[tracks.keyframe == b][ib])
        pairs.append((pa, pb))
    if not pairs:
        return [1.0], []
    tried: dict[float, float] = {}

    def cost(factor: float) -> float:
        if factor not in tried:
            params = guess.params.clone()
            params[:2] *= factor
            tried[factor] = _epipolar_cost(
                model, params, tracks.size, pairs, threshold_px, options.seed
            )
        return tried[factor]

    coarse = [cost(f) for f in options.sweep]
    # the local minima of the coarse grid, best first: a two-view cost can have a false one
    # (very short focal lengths, where the rays crowd together), which the reconstruction of
    # the first keyframes tells apart
    minima = [
        f
        for i, f in enumerate(options.sweep)
        if (i == 0 or coarse[i] <= coarse[i - 1])
        and (i + 1 == len(coarse) or coarse[i] <= coarse[i + 1])
    ]
    minima.sort(key=cost)
    candidates = []
    for best in minima[: options.sweep_candidates]:
        # finer steps around it: the cost is sharp where the rotation between views is wide
        around = [best * 2.0 ** (e / 16) for e in (-3, -2, -1, 0, 1, 2, 3)]
        candidates.append(min(around, key=cost))
    return candidates, [[f, tried[f]] for f in sorted(tried)]


def _window_cost(state: _State, window: int, release_focal: bool) -> float:
    """Reconstruct the first ``window`` keyframes from the state's camera, adjust poses and
    points (and the focal length, with ``release_focal``); the mean squared reprojection error
    (capped at 3 thresholds) of the window's observations, a track left out counting as
    capped. (Over so few keyframes the focal length is poorly determined: released, it drifts
    long as often as not, so a single candidate keeps the sweep's.)"""
    r = state.recon
    if not _start(state, window):
        return math.inf
    for k in range(1, window):
        if not bool(state.registered[k]):
            state.register(k)
    in_window = r.frame < window
    candidates = torch.unique(r.track[in_window])
    state.triangulate(
        candidates[~state.triangulated[candidates]], state.min_parallax, 4 * state.threshold
    )
    adjust(r, state.usable(), release="none", gauge=state.gauge, iterations=10)
    if release_focal:
        adjust(r, state.usable(), release="focal", gauge=state.gauge, iterations=20)
    counts = torch.bincount(r.track[in_window], minlength=r.bearing.shape[0])
    considered = torch.nonzero(in_window & (counts[r.track] >= 2))[:, 0]
    residual, valid = r.residuals(considered)
    ok = valid & state.triangulated[r.track[considered]] & state.registered[r.frame[considered]]
    cap = 3 * state.threshold
    capped = torch.where(ok, residual.norm(dim=-1).clamp(max=cap), cap)
    return float((capped * capped).mean())


def _release_schedule(model: type[CameraModel]) -> Callable[[int], str]:
    """What a full adjustment during the incremental stage releases, by the keyframes
    registered: the focal length alone while the rotation seen is small, then the shape with
    it, the principal point last (released early, while the focal length is still off, it
    wanders to compensate and stays in a false minimum)."""

    def release(registered: int) -> str:
        if registered < 10:
            return "focal"
        if len(model.param_names) == 4:
            return "focal" if registered < 16 else "linear"
        return "shape" if registered < 16 else "all"

    return release


def _reseat(state: _State, options: CalibrationOptions, prior, log) -> None:
    """Try the camera re-expressed from neutral shape parameters, and keep it if it adjusts to a
    lower cost.

    Shape parameters that start neutral while the focal length is still far off can wander
    into a false minimum (DS: xi 0.79, alpha 0.70, the focal length 2.4 times too long, a
    third more cost than the true camera's, on a 93 degree lens). The least-squares fit of
    the same model to the current camera, from neutral shape parameters and its central focal
    length (``unicam.convert.fit``), lands on the neutral side of such a valley; a full
    adjustment from there, its cost compared with the current one, decides.
    """
    from ..convert import fit

    r = state.recon
    model = r.model
    if len(model.param_names) == 4:
        return
    camera = r.camera()
    refit, _ = fit(camera, model, step=max(2, round(max(camera.size) / 48)))
    extra_now, extra_refit = r.params[4:], refit.params.detach()[4:]
    if float((extra_now - extra_refit).abs().max()) < 0.02:
        return
    usable = state.usable()
    current_cost = _data_cost(state, usable, options)
    trial = r.clone()
    trial.params = refit.params.detach().to(F64).clone()
    adjust(trial, usable, release="none", gauge=state.gauge, loss=options.loss,
           scale=options.loss_scale, iterations=10)  # fmt: skip
    for release in ("shape", "all"):
        adjust(trial, usable, release=release, gauge=state.gauge, loss=options.loss,
               scale=options.loss_scale, iterations=options.iterations, prior=prior)  # fmt: skip
    saved = state.recon
    state.recon = trial
    trial_cost = _data_cost(state, usable, options)
    if trial_cost < current_cost:
        log(
            f"re-seated the shape from neutral: cost {current_cost:.4g} -> {trial_cost:.4g} "
            f"(fx {float(saved.params[0]):.2f} -> {float(trial.params[0]):.2f})"
        )
        for name, value in trial.__dict__.items():
            setattr(saved, name, value)
    state.recon = saved


def _data_cost(state: _State, observations: Tensor, options: CalibrationOptions) -> float:
    from .bundle import robust_weights

    residual, valid = state.recon.residuals(observations)
    cost, _ = robust_weights(residual.norm(dim=-1), options.loss, options.loss_scale)
    return float(torch.where(valid, cost, 100 * options.loss_scale**2).sum())


def _prior(model: type[CameraModel], options: CalibrationOptions):
    if options.shape_prior is None or len(model.param_names) == 4:
        return None
    return neutral_prior(model, options.shape_prior)


def _reject_outliers(state: _State, sigmas: float) -> int:
    """Remove the observations whose residual exceeds ``sigmas`` robust standard deviations
    (from the median residual norm); then tracks left with fewer than two views. Returns
    how many observations were removed."""
    r = state.recon
    usable = state.usable()
    residual, valid = r.residuals(usable)
    norm = residual.norm(dim=-1)
    # for a 2-D Gaussian the norm's median is sigma sqrt(2 ln 2)
    sigma = float(norm[valid].median()) / math.sqrt(2 * math.log(2))
    bad = (norm > sigmas * sigma) | ~valid
    state.inlier[usable[bad]] = False
    counts = torch.bincount(r.track[state.usable()], minlength=r.bearing.shape[0])
    state.triangulated &= counts >= 2
    return int(bad.sum())


# ------------------------------------------------------------------------------------------------
# degeneracy: what the motion did not give


def _local_residuals(start: Tensor, end: Tensor, neighbours: int) -> Tensor:
    """Each track's displacement ``end - start`` ``(n, 2)`` against the quadratic fit to the
    displacements of its ``neighbours`` nearest tracks (in ``start``): ``(n,)`` pixels."""
    displacement = end - start
    distance = torch.cdist(start, start)
    distance.fill_diagonal_(math.inf)
    nearest = distance.topk(neighbours, largest=False).indices
    offset = start[nearest] - start[:, None]  # (n, k, 2), centred on the track itself
    # the scale keeps the normal equations well conditioned
    offset = offset / offset.norm(dim=-1).amax(dim=-1).clamp(min=1e-9)[:, None, None]
    x, y = offset[..., 0:1], offset[..., 1:2]
    design = torch.cat([torch.ones_like(x), x, y, x * x, x * y, y * y], dim=-1)
    fit = torch.linalg.lstsq(design, displacement[nearest]).solution  # (n, 6, 2)
    return (fit[:, 0] - displacement).norm(dim=-1)  # the fit's value at the track itself


def _parallax(
    tracks: Tracks, gap: int = 8, neighbours: int = 20, min_common: int = 30
) -> tuple[float, float]:
    """The motion parallax the tracks show, model-free: ``(parallax, noise)`` in pixels.

    A camera that only rotates moves every image point by the same smooth function of its
    position (any central model), so a track's displacement between two keyframes is what a
    quadratic fit to its neighbours' displacements predicts, up to the tracking noise; a
    translating camera moves near and far points differently. ``parallax`` is the median
    over keyframe pairs ``gap`` apart (fewer where the tracks do not last that long) of the
    90th percentile of that misprediction; ``noise`` the median misprediction between
    consecutive keyframes (what the tracker and the fit leave). NaN where no pair of
    keyframes shares ``min_common`` tracks."""
    track_ids = torch.as_tensor(tracks.track, dtype=torch.long)
    keyframe = torch.as_tensor(tracks.keyframe, dtype=torch.long)
    pixel = torch.as_tensor(tracks.pixel, dtype=F64)
    K = len(tracks.keyframes)
    table = torch.full((K, tracks.count), -1, dtype=torch.long)
    table[keyframe, track_ids] = torch.arange(track_ids.numel())

    def per_pair(step: int, statistic: Callable[[Tensor], float]) -> list[float]:
        values = []
        for a in range(K - step):
            both = (table[a] >= 0) & (table[a + step] >= 0)
            if int(both.sum()) < min_common:
                continue
            start, end = pixel[table[a, both]], pixel[table[a + step, both]]
            values.append(statistic(_local_residuals(start, end, neighbours)))
        return values

    noise = per_pair(1, lambda r: float(r.median()))
    signal: list[float] = []
    for step in range(min(gap, K - 1), 1, -1):
        signal = per_pair(step, lambda r: float(r.quantile(0.9)))
        if len(signal) >= 3:
            break
    if not noise or not signal:
        return math.nan, math.nan
    return float(np.median(signal)), float(np.median(noise))


def _degeneracies(report: CalibrationReport, options: CalibrationOptions) -> list[str]:
    """What makes the result untrustworthy whatever its residual says: one line each."""
    found = []
    ratio = report.parallax / max(report.parallax_noise, 1e-9)
    if math.isfinite(ratio) and ratio < options.min_parallax_ratio:
        found.append(
            f"the camera hardly translates: the tracks' parallax is {report.parallax:.3f} px, "
            f"{ratio:.1f} times the tracking noise ({report.parallax_noise:.3f} px; at least "
            f"{options.min_parallax_ratio:g} wanted): the points' depths are not determined "
            "and the reconstruction can trade them for the intrinsics (a pure rotation ended "
            "8-12 px off in tests); translate as well as turn"
        )
    if report.keyframes < options.min_registered_fraction * report.keyframes_tracked:
        found.append(
            f"only {report.keyframes} of {report.keyframes_tracked} keyframes were "
            "reconstructed: the rest of the motion did not fit the camera found"
        )
    if report.tracks < options.min_reliable_tracks:
        found.append(
            f"only {report.tracks} tracks in the final adjustment (at least "
            f"{options.min_reliable_tracks} wanted)"
        )
    if report.predicted_mapping_error > options.flag_uncertainty:
        named = ", ".join(report.poorly_constrained) or "no single parameter"
        found.append(
            f"the predicted mapping error is {report.predicted_mapping_error:.3f} px at 1 sigma "
            f"(above {options.flag_uncertainty:g}; poorly constrained: {named}), and a false "
            "minimum can be several times further off than that"
        )
    return found


# ------------------------------------------------------------------------------------------------
# the covariance and what it says


def mapping_jacobian(camera: CameraModel, step: int | None = None) -> Tensor:
    """The first-order change of the mapping error with the parameters: ``(2 n, P)`` for a
    grid of ``n`` pixels, the rotation that best aligns the two cameras taken out.

    A parameter change ``d`` moves the pixels by ``M d`` (``M`` the result) once the
    rotation that best compensates it is applied, so ``sqrt(|M d|^2 / n)`` is the mapping
    error (Hagemann et al.) of ``camera`` against ``camera + d`` to first order, and
    ``sqrt(trace(M C M^T) / n)`` its expectation for a Gaussian error of covariance ``C``.

    Example:
        >>> from unicam import UCM
        >>> cam = UCM(300.0, 300.0, 320.0, 240.0, 0.6, size=(640, 480), dtype=torch.float64)
        >>> M = mapping_jacobian(cam, step=16)
        >>> # the mapping error of 1 px more fx, fy, cx, cy and of 0.01 more alpha: the principal
        >>> # point, partly compensated by a rotation, costs least
        >>> n = M.shape[0] / 2
        >>> tuple(round(float((M[:, j] * step).pow(2).sum().div(n).sqrt()), 2)
        ...       for j, step in enumerate((1, 1, 1, 1, 0.01)))
        (0.62, 0.46, 0.14, 0.17, 1.14)
    """
    from ..convert import _pixel_grid

    camera = camera.detach().to(F64)
    pixels = _pixel_grid(camera.size, step, F64, camera.device)
    rays, valid = camera.unproject(pixels)
    rays = rays[valid]
    _, J_points, J_params, seen = camera.project_jacobian(rays)
    J_points, J_params = J_points[seen], J_params[seen]
    # rotating the rays by exp(w): d pixel / d w = J_points (-[ray]x)
    J_rotation = (J_points @ -skew(rays[seen])).reshape(-1, 3)
    J_params = J_params.reshape(-1, J_params.shape[-1])
    projection = J_rotation @ torch.linalg.lstsq(J_rotation, J_params).solution
    return J_params - projection


def _uncertainty(
    camera: CameraModel, covariance: Tensor, free: Tensor
) -> tuple[float, dict[str, float]]:
    """The predicted mapping error (1 sigma) from the covariance ``(Q, Q)`` of the free
    parameters ``free`` (indices), and each parameter's own share: the mapping error of it
    at +1 sigma with the others moved by their regression on it."""
    model = type(camera)
    per_parameter = {name: 0.0 for name in model.param_names}
    if free.numel() == 0:
        return 0.0, per_parameter
    M = mapping_jacobian(camera, max(2, round(max(camera.size) / 64)))[:, free]
    pixels = M.shape[0] / 2
    predicted = math.sqrt(max(float(torch.trace(M @ covariance @ M.T)), 0.0) / pixels)
    for j, index in enumerate(free.tolist()):
        column = covariance[:, j] / covariance[j, j].clamp(min=1e-300).sqrt()
        share = float((M @ column).pow(2).sum()) / pixels
        per_parameter[model.param_names[index]] = math.sqrt(share)
    return predicted, per_parameter


# ------------------------------------------------------------------------------------------------
# the entry point


def _as_frames(frames: Any) -> Iterable[np.ndarray]:
    if isinstance(frames, (str, os.PathLike)):
        from .frames import open_frames

        return open_frames(frames)
    if isinstance(frames, Tensor):
        array = frames.detach().cpu()
        if array.ndim == 4 and array.shape[1] == 1:
            array = array[:, 0]
        if array.ndim != 3:
            raise ValueError(
                f"frames as a tensor must be (N, H, W) or (N, 1, H, W), got {tuple(frames.shape)}"
            )
        return array.numpy()
    return frames


class _Threads:
    def __init__(self, count: int | None) -> None:
        self.count = count

    def __enter__(self) -> None:
        self.previous = torch.get_num_threads()
        if self.count is not None:
            torch.set_num_threads(self.count)

    def __exit__(self, *exc) -> None:
        torch.set_num_threads(self.previous)


def calibrate(
    frames: Any,
    model: type[CameraModel] | str,
    *,
    options: CalibrationOptions | None = None,
    log: Callable[[str], None] | None = None,
) -> Calibration:
    """Calibrate a camera from a video of a static scene, with no target and no prior.

    Args:
        frames: the video: a path (a EuRoC ASL folder, a folder of images or a video file,
            see ``unicam.calib.frames.open_frames``), an iterable of grey or colour images
            ``(H, W)`` / ``(H, W, 3)`` (uint8, uint16 or float in [0, 1]), or a tensor
            ``(N, H, W)`` / ``(N, 1, H, W)`` of them.
        model: the camera model (a class or a registry name: ``"ds"``, ``"kb4"``, ...).
        options: ``CalibrationOptions``.
        log: called with a line of text at each step (``print`` shows progress).

    Returns:
        A ``Calibration``: ``.camera`` (float64, at the frames' size), ``.report``.

    Raises:
        CalibrationRefused: a subclass naming why the frames do not determine the camera
            (``TooFewFrames``, ``TooLittleTexture``, ``StaticFrames``, ``NoRotation``,
            ``PoorlyConstrained``, ``ReconstructionFailed``).

    Example:
        >>> from unicam import DS
        >>> from unicam.convert import mapping_error
        >>> from unicam.synthetic import render_sequence
        >>> truth = DS(70.0, 70.0, 63.5, 47.5, xi=-0.2, alpha=0.57, size=(128, 96))
        >>> sequence = render_sequence(truth, frames=40, supersample=2, rotation=0.05)
        >>> result = calibrate(sequence.images, "ds")
        >>> bool(mapping_error(truth, result.camera) < 0.3)
        True
        >>> report = result.report
        >>> report.model, report.frames, set(report.std) == set(DS.param_names)
        ('ds', 40, True)
        >>> from unicam.calib import figure
        >>> picture = figure.draw(result)  # the tracks and their residuals, BGR
        >>> picture.ndim, picture.shape[2]
        (3, 3)
    """
    from .. import get_model

    options = options or CalibrationOptions()
    model = get_model(model) if isinstance(model, str) else model
    log = log or (lambda text: None)
    with _Threads(options.threads):
        return _calibrate(_as_frames(frames), model, options, log)


def calibrate_tracks(
    tracks: Tracks,
    model: type[CameraModel] | str,
    *,
    options: CalibrationOptions | None = None,
    log: Callable[[str], None] | None = None,
) -> Calibration:
    """``calibrate`` from tracks already made (``track``), e.g. a subset of them
    (``Tracks.subset``) with the rest held out to check the result on tracks it did not fit.

    Args:
        tracks: the tracks (``unicam.calib.track``).
        model: the camera model (a class or a registry name).
        options: ``CalibrationOptions`` (its ``tracker`` is not used).
        log: called with a line of text at each step.

    Returns:
        A ``Calibration`` (its ``report.timings["tracking"]`` is 0).

    Raises:
        CalibrationRefused: as ``calibrate``.

    Example:
        >>> import numpy as np
        >>> from unicam import DS
        >>> from unicam.synthetic import render_sequence
        >>> truth = DS(70.0, 70.0, 63.5, 47.5, xi=-0.2, alpha=0.57, size=(128, 96))
        >>> sequence = render_sequence(truth, frames=40, supersample=2, rotation=0.05)
        >>> tracks = track(sequence.images[:, 0].numpy())
        >>> kept = tracks.subset(tracks.track % 5 != 0)  # every fifth track held out
        >>> result = calibrate_tracks(kept, "ds")
        >>> result.tracks.count == kept.count
        True
    """
    from .. import get_model

    options = options or CalibrationOptions()
    model = get_model(model) if isinstance(model, str) else model
    log = log or (lambda text: None)
    with _Threads(options.threads):
        return _from_tracks(tracks, model, options, log, {"tracking": 0.0}, time.perf_counter())


def _calibrate(frames, model, options: CalibrationOptions, log) -> Calibration:
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    start_time = clock

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    tracks = track(frames, options.tracker)
    lap("tracking")
    return _from_tracks(tracks, model, options, log, timings, start_time)


def _from_tracks(
    tracks: Tracks,
    model: type[CameraModel],
    options: CalibrationOptions,
    log,
    timings: dict[str, float],
    start_time: float,
) -> Calibration:
    """The rest of ``calibrate``, from the tracks on."""
    clock = time.perf_counter()

    def lap(name: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    width, height = tracks.size
    log(
        f"tracked {tracks.frames} frames ({width} x {height}): {len(tracks.keyframes)} keyframes, "
        f"{tracks.count} tracks, {tracks.track.shape[0]} observations ({timings['tracking']:.1f} s)"
    )
    if tracks.frames < options.min_frames:
        raise TooFewFrames(
            f"too few frames: {tracks.frames}, a calibration needs at least {options.min_frames} "
            "frames of a moving camera"
        )
    if tracks.detected.size == 0 or tracks.detected[0] < options.min_corners:
        found = int(tracks.detected[0]) if tracks.detected.size else 0
        raise TooLittleTexture(
            f"too little texture: {found} corners in the first frame, at least "
            f"{options.min_corners} are needed (point the camera at a textured, well-lit scene)"
        )
    if len(tracks.keyframes) < options.min_keyframes:
        motion = float(np.median(tracks.frame_motion[1:])) if tracks.frames > 1 else 0.0
        total = float(tracks.motion.sum())
        raise StaticFrames(
            f"the frames are (nearly) static: the tracks moved {total:.1f} px in all (median "
            f"{motion:.3f} px a frame), giving {len(tracks.keyframes)} keyframes where "
            f"{options.min_keyframes} are needed; move and turn the camera"
        )
    parallax, parallax_noise = _parallax(tracks)
    guess = size_guess(model, tracks.size)
    threshold = max(0.75, (width + height) / 616)  # RANSAC's at the end, pixels (2 at 752 x 480)
    K = len(tracks.keyframes)
    window = min(options.sweep_keyframes, K)
    # --- the focal sweep, then the reconstruction of the first keyframes ---
    factors, sweep = _focal_sweep(tracks, guess, options, threshold)
    best_cost = min(c for _, c in sweep) if sweep else threshold**2
    # loose thresholds while the shape parameters are still neutral: the sweep's own
    # epipolar error says how far the guess is from rigid geometry
    loose = min(max(threshold, 3 * math.sqrt(best_cost)), 12 * threshold)
    state, chosen = None, math.inf
    tried = []
    for factor in factors:
        start = guess.params.clone()
        start[:2] *= factor
        trial = _State(
            tracks,
            model.from_params(start, tracks.size),
            torch.Generator().manual_seed(options.seed),
        )
        trial.base_threshold, trial.threshold = threshold, loose
        trial.min_parallax = options.min_parallax
        cost = _window_cost(trial, window, release_focal=len(factors) > 1)
        tried.append(f"{float(start[0]):.1f} -> {float(trial.recon.params[0]):.1f} ({cost:.3f})")
        if cost < chosen:
            state, chosen = trial, cost
    log(
        "focal sweep: "
        + " ".join(f"{f * float(guess.params[0]):.1f}:{c:.2f}" for f, c in sweep)
        + "; first keyframes from "
        + ", ".join(tried)
    )
    if state is None:
        raise ReconstructionFailed(
            f"no reconstruction could be started from keyframe 0 and any of the next "
            f"{window - 1} at the focal lengths tried: the tracks may be too few or the motion "
            "too small"
        )
    stages: list[dict] = []
    lap("sweep")
    # --- incremental ---
    _grow(state, range(K), options, _release_schedule(model), log, stages)
    lap("incremental")
    registered = int(state.registered.sum())
    if registered < options.min_keyframes:
        raise ReconstructionFailed(
            f"only {registered} of {K} keyframes could be reconstructed consistently"
        )
    rotation = state.max_rotation()
    if rotation < options.min_rotation:
        raise NoRotation(
            f"the camera does not rotate: the largest rotation between keyframes is "
            f"{rotation:.2f} deg (at least {options.min_rotation:g} needed); pure or forward "
            "translation does not determine the focal length, turn the camera while recording"
        )
    # --- final adjustment ---
    prior = _prior(model, options)
    outliers = 0
    for release in ("focal", "shape", "all") if len(model.param_names) > 4 else ("focal", "linear"):
        result = adjust(
            state.recon, state.usable(), release=release, gauge=state.gauge, loss=options.loss,
            scale=options.loss_scale, iterations=options.iterations, prior=prior,
        )  # fmt: skip
        stages.append(_stage(f"final {release}", result, state))
        log(
            f"final adjustment ({release}): {result.iterations} iterations, rms {_rms(state):.3f} px"
        )
    _reseat(state, options, prior, log)
    _tighten(state)
    _retriangulate(state, options)
    for round_ in range(2):
        removed = _reject_outliers(state, options.outlier_sigma)
        outliers += removed
        result = adjust(
            state.recon, state.usable(), release="all", gauge=state.gauge, loss=options.loss,
            scale=options.loss_scale, iterations=options.iterations, prior=prior,
        )  # fmt: skip
        stages.append(_stage(f"outliers {round_ + 1}", result, state))
        log(
            f"removed {removed} outliers, adjusted again: {result.iterations} iterations, rms "
            f"{_rms(state):.3f} px"
        )
    at_bound = result.at_bound
    lap("final")
    # --- uncertainty ---
    recon = state.recon
    camera = recon.camera()
    usable = state.usable()
    held = [model.param_names.index(n) for n in at_bound]
    free = torch.tensor(
        [j for j in range(len(model.param_names)) if j not in held], dtype=torch.long
    )
    release = ",".join(model.param_names[j] for j in free.tolist()) or "none"
    covariance, _ = intrinsics_covariance(
        recon, usable, release=release, gauge=state.gauge, loss=options.loss,
        scale=options.loss_scale, prior=prior,
    )  # fmt: skip
    predicted, shares = _uncertainty(camera, covariance, free)
    lap("uncertainty")
    names = model.param_names
    std = {n: 0.0 for n in names}
    for j, index in enumerate(free.tolist()):
        std[names[index]] = float(covariance[j, j].clamp(min=0).sqrt())
    correlation = torch.eye(len(names), dtype=F64)
    if free.numel():
        d = covariance.diagonal().clamp(min=1e-300).sqrt()
        block = covariance / (d[:, None] * d[None, :])
        correlation[free[:, None], free[None, :]] = block
    poorly = [n for n in names if shares[n] > options.flag_uncertainty]
    # parameters the data leave (nearly) open: the prior, not the frames, sets their value
    by_prior = [n for n, (_, width) in (prior or {}).items() if std[n] > 0.5 * width]
    residual, valid = recon.residuals(usable)
    norm = residual.norm(dim=-1)[valid]
    all_residuals = np.full((recon.track.shape[0], 2), np.nan)
    all_residuals[usable.numpy()] = residual.numpy()
    used = np.zeros(recon.track.shape[0], dtype=bool)
    used[usable.numpy()] = True
    report = CalibrationReport(
        model=model.name,
        size=tracks.size,
        params={n: float(v) for n, v in zip(names, camera.params.tolist(), strict=True)},
        start={n: float(v) for n, v in zip(names, guess.params.tolist(), strict=True)},
        std=std,
        correlation=correlation.tolist(),
        predicted_mapping_error=predicted,
        parameter_mapping_error=shares,
        poorly_constrained=poorly,
        set_by_prior=by_prior,
        at_bound=list(at_bound),
        reprojection_rms=float(torch.sqrt((norm * norm).mean())),
        reprojection_median=float(norm.median()),
        frames=tracks.frames,
        keyframes=registered,
        keyframes_tracked=K,
        tracks=int(torch.unique(recon.track[usable]).numel()),
        observations=int(usable.numel()),
        outliers=outliers,
        max_rotation=rotation,
        focal_sweep=[[f, c] for f, c in sweep],
        stages=stages,
        seconds=time.perf_counter() - start_time,
        timings=timings,
        tracker={
            "tracks": tracks.count,
            "observations": int(tracks.track.shape[0]),
            "cut": dict(tracks.cut),
            "corners_first_keyframe": int(tracks.detected[0]),
        },
        parallax=parallax,
        parallax_noise=parallax_noise,
        reliable=True,
        warnings=[],
    )
    report.warnings = _degeneracies(report, options)
    report.reliable = not report.warnings
    log(report.summary())
    if options.max_uncertainty is not None and predicted > options.max_uncertainty:
        named = ", ".join(poorly) if poorly else "the intrinsics together"
        raise PoorlyConstrained(
            f"the motion does not determine the camera: the predicted mapping error is "
            f"{predicted:.2f} px at 1 sigma (at most {options.max_uncertainty:g} accepted); "
            f"poorly constrained: {named}"
        )
    return Calibration(camera, report, tracks, recon, used, all_residuals)
