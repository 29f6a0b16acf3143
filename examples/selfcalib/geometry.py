"""The geometric start and the guard: the calibrator's camera on the same frames, and the
reprojection error of tracks it did not fit, which needs no reference.

``start_from_geometry`` tracks a sequence's frames (``unicam.calib.track``), holds every
``holdout``-th track out, calibrates from the others (``unicam.calib.calibrate_tracks``) and
builds a ``Guard`` from the held-out ones. ``Guard.error(camera)`` re-solves the held-out
points with the intrinsics fixed at ``camera`` and the keyframe poses held at the calibrator's
(a few Levenberg-Marquardt iterations) and returns the RMS reprojection error of the held-out
observations: a camera that drifts along the focal-rotation valley of the photometric loss
does not fit the rotations the calibrator measured, and these tracks see it without any
ground truth. (Re-solving the poses too, ``poses="solved"``, lets them absorb a focal error:
that guard then ranks cameras pixels off the truth by their distortion's shape alone.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from unicam import CameraModel
from unicam.calib import (
    CalibrationOptions,
    CalibrationRefused,
    Reconstruction,
    adjust,
    calibrate_tracks,
    track,
)
from unicam.calib.geometry import triangulate

F64 = torch.float64


class Guard:
    """The held-out tracks as a reconstruction whose intrinsics are set from outside.

    Args:
        reconstruction: the calibrator's final ``Reconstruction`` (its keyframe poses start
            every re-solve; its own tracks are not used).
        held_out: the held-out ``Tracks`` (same keyframes as the calibrator's).
        registered: ``(K,)`` bool, the keyframes the calibrator reconstructed.
        iterations: Levenberg-Marquardt iterations of each re-solve.
        min_observations: a keyframe seeing fewer held-out observations than this is left
            out (its pose would rest on too few tracks).
        max_start_error: observations farther than this (pixels) from the calibrator's camera
            after the first solve are outliers, left out of every later error.
        poses: ``"fixed"``: the keyframe poses stay the calibrator's, only the held-out points
            are re-solved (the default: the poses then pin the focal length, which free poses
            absorb); ``"solved"``: poses and points re-solved at every camera.

    ``error(camera)``: ``(rms px, the re-solved Reconstruction)``; the camera may be at any
    size (it is resized to the tracks' own).
    """

    def __init__(
        self,
        reconstruction: Reconstruction,
        held_out,
        registered: np.ndarray,
        iterations: int = 15,
        min_observations: int = 8,
        max_start_error: float = 3.0,
        poses: str = "fixed",
    ) -> None:
        if poses not in ("fixed", "solved"):
            raise ValueError(f"poses must be 'fixed' or 'solved', got {poses!r}")
        self.poses = poses
        self.size = tuple(reconstruction.size)
        self.model = reconstruction.model
        self.iterations = iterations
        camera = reconstruction.camera()
        keyframe = torch.as_tensor(held_out.keyframe, dtype=torch.long)
        track_ids = torch.as_tensor(held_out.track, dtype=torch.long)
        pixel = torch.as_tensor(held_out.pixel, dtype=F64)
        counts = torch.bincount(keyframe, minlength=len(registered))
        usable_frame = torch.as_tensor(registered, dtype=torch.bool) & (counts >= min_observations)
        keep = usable_frame[keyframe]
        # a track needs two usable views
        seen = torch.bincount(track_ids[keep], minlength=held_out.count)
        keep &= seen[track_ids] >= 2
        if int(keep.sum()) < 20 or int(usable_frame.sum()) < 2:
            raise CalibrationRefused("too few held-out tracks for the guard")
        track_ids, keyframe, pixel = track_ids[keep], keyframe[keep], pixel[keep]
        _, track_ids = torch.unique(track_ids, return_inverse=True)
        M = int(track_ids.max()) + 1
        R, t = reconstruction.R.clone(), reconstruction.t.clone()
        # midpoint triangulation with the calibrator's camera and poses
        rays, valid = camera.unproject(pixel)
        world_rays = (R[keyframe].transpose(-1, -2) @ rays[..., None])[..., 0]
        centres = -(R[keyframe].transpose(-1, -2) @ t[keyframe][..., None])[..., 0]
        order = torch.argsort(track_ids * (len(registered) + 1) + keyframe, stable=True)
        track_ids, keyframe, pixel = track_ids[order], keyframe[order], pixel[order]
        world_rays, centres, valid = world_rays[order], centres[order], valid[order]
        lengths = torch.bincount(track_ids, minlength=M)
        L = int(lengths.max())
        first = torch.cumsum(lengths, 0) - lengths
        slot = torch.arange(len(track_ids)) - first[track_ids]
        directions = torch.zeros(M, L, 3, dtype=F64)
        origins = torch.zeros(M, L, 3, dtype=F64)
        weight = torch.zeros(M, L, dtype=F64)
        directions[track_ids, slot] = world_rays
        origins[track_ids, slot] = centres
        weight[track_ids, slot] = valid.to(F64)
        points, _ = triangulate(directions, origins, weight)
        anchor = keyframe[first]
        in_anchor = (R[anchor] @ points[..., None])[..., 0] + t[anchor]
        distance = in_anchor.norm(dim=-1).clamp(min=1e-9)
        frames = torch.nonzero(usable_frame)[:, 0]
        self.base = Reconstruction(
            model=self.model,
            size=self.size,
            params=camera.params.clone(),
            R=R,
            t=t,
            bearing=in_anchor / distance[:, None],
            inverse_depth=1 / distance,
            anchor=anchor,
            track=track_ids,
            frame=keyframe,
            pixel=pixel,
        )
        # the gauge: the first usable keyframe's pose and its distance to the second
        self.gauge = (int(frames[0]), int(frames[1]))
        self.frames_free = usable_frame.clone()
        self.observations = torch.arange(len(track_ids))
        start, solved = self._solve(camera.params, self.observations, iterations=2 * iterations)
        residual, ok = solved.residuals()
        self.base = solved
        self.inliers = torch.nonzero(ok & (residual.norm(dim=-1) < max_start_error))[:, 0]
        self.tracks = int(torch.unique(track_ids[self.inliers]).numel())
        self.start_error = self.error(camera)[0]

    def _solve(self, params: Tensor, observations: Tensor, iterations: int):
        recon = self.base.clone()
        recon.params = params.detach().to(F64).cpu().clone()
        fixed = self.poses == "fixed"
        adjust(
            recon,
            observations,
            frames_free=torch.zeros_like(self.frames_free) if fixed else self.frames_free,
            release="none",
            gauge=None if fixed else self.gauge,
            loss="huber",
            scale=1.0,
            iterations=iterations,
        )
        residual, valid = recon.residuals(observations)
        norm = torch.where(valid, residual.norm(dim=-1), torch.full_like(residual[:, 0], 1e3))
        return float(torch.sqrt((norm * norm).mean())), recon

    def error(self, camera: CameraModel) -> tuple[float, Reconstruction]:
        """The held-out tracks' RMS reprojection error (pixels at the tracks' size) under
        ``camera``'s intrinsics, the points re-solved (the keyframe poses too with
        ``poses="solved"``); a point the camera cannot see counts 1000 px."""
        if not isinstance(camera, self.model):
            raise TypeError(f"the guard holds a {self.model.name} camera, got {camera.name}")
        if tuple(camera.size) != self.size:
            camera = camera.resize(self.size)
        return self._solve(camera.params, self.inliers, self.iterations)


@dataclass
class GeometricStart:
    """One sequence's geometric calibration: the camera at the sequence's original size, the
    guard (None if it could not be built), what the calibrator reported, and why it refused
    (``refused``; then ``camera`` is None)."""

    camera: CameraModel | None
    guard: Guard | None
    report: dict = field(default_factory=dict)
    refused: str | None = None
    seconds: float = 0.0


def start_from_geometry(
    sequence, model: type[CameraModel], holdout: int = 5, log=print, guard_poses: str = "fixed"
):
    """Track ``sequence.frames`` (the training resolution), hold every ``holdout``-th track
    out for the guard, calibrate from the rest (never refused for its predicted uncertainty
    alone: that is reported as ``predicted_mapping_error_px``, and a result the calibrator
    flags as unreliable, ``reliable`` False with its ``warnings``, is still the start: in
    every flagged case measured it was closer to the truth than the size guess); a
    ``GeometricStart``. ``guard_poses``: the guard's ``poses`` (``Guard``)."""
    clock = time.perf_counter()
    frames = [frame[0].numpy() for frame in sequence.frames]
    try:
        tracks = track(frames)
        chosen = tracks.track % holdout == holdout - 1
        # No refusal for a large predicted uncertainty: a loosely determined camera is still a
        # far better start than the size guess, its uncertainty is reported, and the guard
        # watches what the learned stage does with it.
        options = CalibrationOptions(max_uncertainty=None)
        calibration = calibrate_tracks(tracks.subset(~chosen), model, options=options)
    except CalibrationRefused as refusal:
        return GeometricStart(None, None, refused=str(refusal), seconds=time.perf_counter() - clock)
    registered = np.zeros(len(tracks.keyframes), dtype=bool)
    registered[
        np.unique(calibration.reconstruction.frame[torch.from_numpy(calibration.used)].numpy())
    ] = True
    guard = None
    try:
        guard = Guard(
            calibration.reconstruction, tracks.subset(chosen), registered, poses=guard_poses
        )
    except CalibrationRefused as refusal:
        log(f"{sequence.name}: no guard ({refusal})")
    camera = calibration.camera.resize(sequence.size)
    report = {
        "reprojection_rms_px": calibration.report.reprojection_rms,
        "predicted_mapping_error_px": calibration.report.predicted_mapping_error,
        "keyframes": calibration.report.keyframes,
        "tracks": calibration.report.tracks,
        "held_out_tracks": guard.tracks if guard is not None else 0,
        "max_rotation_deg": calibration.report.max_rotation,
        "parallax_px": calibration.report.parallax,
        "parallax_noise_px": calibration.report.parallax_noise,
        "reliable": calibration.report.reliable,
        "warnings": calibration.report.warnings,
    }
    return GeometricStart(camera, guard, report, seconds=time.perf_counter() - clock)
