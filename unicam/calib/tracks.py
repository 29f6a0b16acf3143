"""Point tracks through a video: corners, pyramidal KLT and a re-alignment at keyframes.

Corners (Shi-Tomasi) are detected at keyframes and followed frame to frame by OpenCV's
pyramidal Lucas-Kanade, each step checked forward and backward. Frame-to-frame tracking
drifts (a few tenths of a pixel over tens of frames), which biases the intrinsics a bundle
adjustment recovers, so at every keyframe each track is re-aligned to the patch it was born
with: an affine warp with gain and bias, fitted by Gauss-Newton on bicubic samples of the
keyframe (all tracks in one batch), its centre becoming the track's position there and the
point KLT follows on. A track is cut when that fit is poor (a normalised cross-correlation
far below that of the keyframe's other tracks: occlusions and drift stand out above the
image noise) or lands far from where KLT put it. New corners fill the image where
tracks are missing. A new keyframe starts when the tracks' median motion since the last one
passes a threshold, or when too many of them died.

OpenCV (``pip install unicam[calib]``) is imported when tracking starts, not with the module.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from .frames import opencv

__all__ = ["TrackerOptions", "Tracks", "track"]


@dataclass
class TrackerOptions:
    """How ``track`` follows points. Sizes in pixels scale with the image when left at None.

    Attributes:
        max_corners: at most this many live tracks (None: one per ``spacing^2`` pixels).
        spacing: the least distance between corners (None: ``(W + H) / 80``, at least the
            patch's half-size).
        quality: Shi-Tomasi's quality level (relative to the strongest corner).
        patch: half-size of the re-alignment patch (None: ``(W + H) / 60``, at least 5; a
            patch is ``2 patch + 1`` pixels wide).
        window: KLT's window size (odd; None: ``patch``, at least 15, made odd).
        levels: KLT's pyramid levels above the image.
        forward_backward: largest forward-backward disagreement of one KLT step, pixels.
        keyframe_motion: median track motion since the last keyframe that starts a new one
            (None: ``(W + H) / 40``).
        keyframe_survival: a new keyframe also starts when fewer than this fraction of the
            last keyframe's tracks are alive.
        refine: re-align tracks to their birth patch at keyframes.
        min_correlation: the least normalised cross-correlation of a re-aligned patch.
        dissimilarity: a re-aligned patch is also cut when its dissimilarity (1 - the
            correlation) exceeds this many times the median of the keyframe's tracks: image
            noise sets the median, occlusions and drift stand out above it.
        max_shift: cut a track whose re-aligned position is farther than this from KLT's.
        max_frames: read at most this many frames (None: all).

    Example:
        >>> options = TrackerOptions(forward_backward=0.5).resolved((752, 480))
        >>> options.patch, options.window, options.keyframe_motion
        (21, 21, 30.8)
    """

    max_corners: int | None = None
    spacing: float | None = None
    quality: float = 0.005
    patch: int | None = None
    window: int | None = None
    levels: int = 3
    forward_backward: float = 0.25
    keyframe_motion: float | None = None
    keyframe_survival: float = 0.6
    refine: bool = True
    min_correlation: float = 0.8
    dissimilarity: float = 4.0
    max_shift: float = 1.5
    max_frames: int | None = None

    def resolved(self, size: tuple[int, int]) -> TrackerOptions:
        """A copy with every size left at None filled in for an image of ``size``."""
        width, height = size
        scale = (width + height) / 2
        patch = self.patch if self.patch is not None else max(5, round(scale / 30))
        spacing = self.spacing if self.spacing is not None else max(patch + 1.0, scale / 40)
        window = self.window if self.window is not None else max(15, patch)
        window += 1 - window % 2
        corners = self.max_corners
        if corners is None:
            corners = max(50, int(width * height / spacing**2))
        motion = self.keyframe_motion if self.keyframe_motion is not None else scale / 20
        return TrackerOptions(
            **{
                **self.__dict__,
                "patch": patch,
                "spacing": spacing,
                "window": window,
                "max_corners": corners,
                "keyframe_motion": motion,
            }
        )


@dataclass
class Tracks:
    """Tracks observed at keyframes: what bundle adjustment takes.

    Attributes:
        size: ``(width, height)`` of the frames.
        frames: how many frames were read.
        keyframes: ``(K,)`` the frame index of each keyframe.
        track: ``(N,)`` the track of each observation.
        keyframe: ``(N,)`` the keyframe (0 to K - 1) of each observation.
        pixel: ``(N, 2)`` float64 pixel positions.
        quality: ``(N,)`` the normalised cross-correlation of each observation's patch with
            the track's birth patch after re-alignment (1 at birth, and without it).
        detected: ``(K,)`` corners detected at each keyframe (new tracks).
        alive: ``(K,)`` tracks alive at each keyframe (observations there).
        motion: ``(K,)`` the median motion of the tracks from the previous keyframe, pixels.
        frame_motion: ``(frames,)`` the median motion of the tracks between consecutive
            frames (0 for the first), pixels.
        cut: how many tracks the re-alignment cut, and how many the forward-backward check.
        options: the resolved tracker options.
        snapshot: ``(H, W)`` uint8, the middle keyframe's image (for pictures of the tracks).
        snapshot_keyframe: which keyframe it is.

    Example:
        >>> from unicam import UCM
        >>> from unicam.synthetic import render_sequence
        >>> camera = UCM(50.0, 50.0, 47.5, 31.5, alpha=0.6, size=(96, 64))
        >>> tracks = track(render_sequence(camera, frames=16, supersample=2).images[:, 0].numpy())
        >>> tracks.pixel.shape == (tracks.track.shape[0], 2), int(tracks.lengths().min()) >= 1
        (True, True)
        >>> short = tracks.subset(tracks.keyframe == 0)  # the first keyframe's observations
        >>> bool((short.keyframe == 0).all()), short.count == short.track.shape[0]
        (True, True)
    """

    size: tuple[int, int]
    frames: int
    keyframes: np.ndarray
    track: np.ndarray
    keyframe: np.ndarray
    pixel: np.ndarray
    quality: np.ndarray
    detected: np.ndarray
    alive: np.ndarray
    motion: np.ndarray
    frame_motion: np.ndarray
    cut: dict = field(default_factory=dict)
    options: TrackerOptions | None = None
    snapshot: np.ndarray | None = None
    snapshot_keyframe: int = 0

    @property
    def count(self) -> int:
        """The number of tracks."""
        return int(self.track.max()) + 1 if self.track.size else 0

    def lengths(self) -> np.ndarray:
        """``(T,)`` how many keyframes see each track."""
        return np.bincount(self.track, minlength=self.count)

    def subset(self, observations: np.ndarray) -> Tracks:
        """The tracks keeping only ``observations`` (a boolean mask or indices), renumbered."""
        keep = np.zeros(self.track.shape[0], dtype=bool)
        keep[observations] = True
        _, track = np.unique(self.track[keep], return_inverse=True)
        fields = dict(self.__dict__)
        fields.update(
            track=track,
            keyframe=self.keyframe[keep],
            pixel=self.pixel[keep],
            quality=self.quality[keep],
        )
        return Tracks(**fields)


def _grey(frame: np.ndarray) -> np.ndarray:
    """A frame as a 2-D uint8 array (colour is converted, other depths rescaled)."""
    cv2 = opencv("tracking")
    image = np.asarray(frame)
    if image.ndim == 3 and image.shape[2] in (3, 4):
        image = cv2.cvtColor(
            image, cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        )
    elif image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim != 2:
        raise ValueError(f"a frame must be (H, W) or (H, W, 3), got shape {image.shape}")
    if image.dtype == np.uint8:
        return np.ascontiguousarray(image)
    if np.issubdtype(image.dtype, np.floating):
        return np.clip(np.round(image * 255), 0, 255).astype(np.uint8)
    if image.dtype == np.uint16:
        return (image >> 8).astype(np.uint8)
    raise ValueError(f"frames must be uint8, uint16 or float in [0, 1], got {image.dtype}")


# ------------------------------------------------------------------------------------------------
# the affine re-alignment


class _Aligner:
    """Batched Gauss-Newton alignment of birth patches into a keyframe: an affine warp of the
    patch coordinates and a gain and bias of the intensities."""

    def __init__(self, half: int) -> None:
        self.half = half
        offsets = torch.arange(-half, half + 1, dtype=torch.float64)
        y, x = torch.meshgrid(offsets, offsets, indexing="ij")
        self.coords = torch.stack((x.reshape(-1), y.reshape(-1)), -1)  # (P, 2)
        sigma = 0.6 * half
        # a soft window: the affine model fits the middle of a patch best
        self.window = torch.exp(-(self.coords**2).sum(-1) / (2 * sigma * sigma))

    def sample(self, image: torch.Tensor, points: torch.Tensor, gradient: bool):
        """Bicubic samples ``(n, P)`` of ``image`` ``(H, W)`` at ``points`` ``(n, P, 2)`` and,
        with ``gradient``, the interpolant's gradient ``(n, P, 2)``."""
        height, width = image.shape
        scale = torch.tensor([2 / (width - 1), 2 / (height - 1)], dtype=torch.float64)
        grid = (points * scale - 1).to(torch.float32)
        if gradient:
            grid.requires_grad_(True)
        with torch.enable_grad() if gradient else torch.no_grad():
            values = F.grid_sample(
                image[None, None], grid[None], mode="bicubic", padding_mode="border",
                align_corners=True,
            )[0, 0]  # fmt: skip
            if not gradient:
                return values.double(), None
            (grad,) = torch.autograd.grad(values.sum(), grid)
        return values.detach().double(), grad.double() * scale

    def align(
        self,
        image: torch.Tensor,
        templates: torch.Tensor,
        centre: torch.Tensor,
        A: torch.Tensor,
        iterations: int = 12,
    ):
        """Fit ``(centre (n, 2), A (n, 2, 2), correlation (n,))`` of ``templates`` ``(n, P)``
        into ``image``, starting from ``centre``, ``A``: patch coordinates ``x`` go to
        ``centre + A x``, intensities ``t`` to ``gain t + bias``.

        (A homography in place of the affine warp, tried for the foreshortening of long
        tracks, tracked no better: 0.044 px median error against 0.033 at 752 x 480.)
        """
        n = centre.shape[0]
        gain = torch.ones(n, dtype=torch.float64)
        bias = torch.zeros(n, dtype=torch.float64)
        x = self.coords
        w = self.window
        eye = torch.eye(8, dtype=torch.float64)
        for _ in range(iterations):
            points = centre[:, None, :] + x @ A.transpose(-1, -2)
            values, grad = self.sample(image, points, True)
            residual = gain[:, None] * values + bias[:, None] - templates  # (n, P)
            gx, gy = (gain[:, None, None] * grad).unbind(-1)
            # d residual / d (cx, cy, a11, a12, a21, a22, gain, bias)
            J = torch.stack(
                (gx, gy, gx * x[:, 0], gx * x[:, 1], gy * x[:, 0], gy * x[:, 1], values,
                 torch.ones_like(values)), -1,
            )  # fmt: skip
            Jw = J * w[None, :, None]
            H = Jw.transpose(-1, -2) @ J
            H = H + 1e-9 * eye * H.diagonal(dim1=-2, dim2=-1).mean(-1)[:, None, None]
            gradient = (Jw * residual[..., None]).sum(-2)
            step, info = torch.linalg.solve_ex(H, -gradient[..., None])
            step = torch.where((info == 0)[:, None, None], step, 0.0)[..., 0]
            # keep steps sane: a patch never jumps more than a pixel per iteration
            shift = step[:, :2].norm(dim=-1, keepdim=True)
            step = step * torch.where(shift > 1.0, 1.0 / shift, 1.0)
            centre = centre + step[:, :2]
            A = A + step[:, 2:6].reshape(n, 2, 2)
            gain, bias = gain + step[:, 6], bias + step[:, 7]
            if float(step[:, :2].abs().max()) < 1e-4:
                break
        points = centre[:, None, :] + x @ A.transpose(-1, -2)
        values, _ = self.sample(image, points, False)
        correlation = _weighted_correlation(values, templates, w)
        return centre, A, correlation


def _weighted_correlation(a: torch.Tensor, b: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    w = w / w.sum()
    da = a - (a * w).sum(-1, keepdim=True)
    db = b - (b * w).sum(-1, keepdim=True)
    num = (w * da * db).sum(-1)
    den = torch.sqrt((w * da * da).sum(-1) * (w * db * db).sum(-1)).clamp(min=1e-12)
    return num / den


# ------------------------------------------------------------------------------------------------
# tracking


def _valid_region(frames: list[np.ndarray], margin: int) -> np.ndarray:
    """Where the image has content: pixels that are not black in every one of the first
    frames (a fisheye's corners outside its image circle are), shrunk by ``margin``."""
    cv2 = opencv("tracking")
    brightest = np.maximum.reduce(frames)
    mask = (brightest > 2).astype(np.uint8)
    kernel = np.ones((2 * margin + 1, 2 * margin + 1), np.uint8)
    mask = cv2.erode(mask, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return mask


def track(frames: Iterable[np.ndarray], options: TrackerOptions | None = None) -> Tracks:
    """Follow corners through ``frames`` and return their observations at keyframes.

    Args:
        frames: grey (or colour) images ``(H, W)``, all of one size: uint8, uint16 or float
            in [0, 1]. Read once, in order (an iterator over a video works).
        options: ``TrackerOptions`` (sizes scale with the image by default).

    Returns:
        ``Tracks``. The first frame is always a keyframe.

    Example:
        >>> from unicam import DS
        >>> from unicam.synthetic import render_sequence
        >>> camera = DS(60.0, 60.0, 47.5, 31.5, xi=-0.2, alpha=0.57, size=(96, 64))
        >>> sequence = render_sequence(camera, frames=12, supersample=2)
        >>> tracks = track(sequence.images[:, 0].numpy())
        >>> int(tracks.keyframes[0]), tracks.pixel.shape[1], bool(tracks.count > 20)
        (0, 2, True)
    """
    cv2 = opencv("tracking")
    iterator = iter(frames)
    first = next(iterator, None)
    if first is None:
        raise ValueError("frames is empty")
    first = _grey(first)
    height, width = first.shape
    options = (options or TrackerOptions()).resolved((width, height))
    half = int(options.patch)
    aligner = _Aligner(half)
    klt = {
        "winSize": (int(options.window), int(options.window)),
        "maxLevel": int(options.levels),
        "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 40, 0.005),
    }
    # observations
    obs_track: list[np.ndarray] = []
    obs_keyframe: list[np.ndarray] = []
    obs_pixel: list[np.ndarray] = []
    obs_quality: list[np.ndarray] = []
    keyframes: list[int] = []
    detected: list[int] = []
    alive_at: list[int] = []
    motions: list[float] = []
    frame_motion: list[float] = [0.0]
    cut = {"forward_backward": 0, "realignment": 0, "left_image": 0}
    # live tracks
    ids = np.zeros(0, dtype=np.int64)
    points = np.zeros((0, 2), dtype=np.float64)
    at_keyframe = np.zeros((0, 2), dtype=np.float64)  # where each was at the last keyframe
    templates = torch.zeros(0, (2 * half + 1) ** 2, dtype=torch.float64)
    affine = torch.zeros(0, 2, 2, dtype=torch.float64)
    next_id = 0
    snapshots: dict[int, np.ndarray] = {}
    head = [first]
    for _ in range(9):  # a few frames to find the image's valid region
        frame = next(iterator, None)
        if frame is None:
            break
        head.append(_grey(frame))
    for frame in head[1:]:
        if frame.shape != first.shape:
            raise ValueError(f"frames differ in size: {first.shape[::-1]} and {frame.shape[::-1]}")
    region = _valid_region(head, half + 2)
    limit = options.max_frames

    def stream():
        yield from head
        for frame in iterator:
            yield _grey(frame)

    def inside(p: np.ndarray) -> np.ndarray:
        u, v = np.round(p[:, 0]).astype(int), np.round(p[:, 1]).astype(int)
        ok = (u >= 0) & (u < width) & (v >= 0) & (v < height)
        ok[ok] &= region[v[ok], u[ok]] > 0
        return ok

    previous = None
    count = 0
    for index, image in enumerate(stream()):
        if limit is not None and index >= limit:
            break
        if image.shape != first.shape:
            raise ValueError(f"frames differ in size: {first.shape[::-1]} and {image.shape[::-1]}")
        count += 1
        new_keyframe = index == 0
        if index > 0:
            if points.shape[0]:
                p0 = points.astype(np.float32)[:, None]
                p1, status, _ = cv2.calcOpticalFlowPyrLK(previous, image, p0, None, **klt)
                back, status_back, _ = cv2.calcOpticalFlowPyrLK(image, previous, p1, None, **klt)
                p1, back = p1[:, 0].astype(np.float64), back[:, 0].astype(np.float64)
                error = np.linalg.norm(back - points, axis=1)
                ok = (status[:, 0] == 1) & (status_back[:, 0] == 1)
                ok &= error < options.forward_backward
                cut["forward_backward"] += int((~ok).sum())
                in_image = inside(p1)
                cut["left_image"] += int((ok & ~in_image).sum())
                ok &= in_image
                step = np.linalg.norm(p1 - points, axis=1)
                frame_motion.append(float(np.median(step[ok])) if ok.any() else 0.0)
                ids, points, at_keyframe = ids[ok], p1[ok], at_keyframe[ok]
                kept = torch.from_numpy(ok)
                templates, affine = templates[kept], affine[kept]
            else:
                frame_motion.append(0.0)
            survived = ids.shape[0] / max(alive_at[-1], 1)
            moved = np.median(np.linalg.norm(points - at_keyframe, axis=1)) if ids.size else 0.0
            new_keyframe = moved >= options.keyframe_motion or survived < options.keyframe_survival
        if new_keyframe:
            keyframe = len(keyframes)
            image_t = torch.from_numpy(image).float() / 255
            quality = np.ones(ids.shape[0])
            if index > 0 and ids.size:
                if options.refine:
                    centre = torch.from_numpy(points)
                    centre_new, A, correlation = aligner.align(image_t, templates, centre, affine)
                    shift = (centre_new - centre).norm(dim=-1)
                    det = torch.linalg.det(A)
                    ok = (correlation >= options.min_correlation) & (shift <= options.max_shift)
                    distance = 1 - correlation
                    typical = float(distance.median()) if distance.numel() else 0.0
                    ok &= distance <= options.dissimilarity * max(typical, 1e-4)
                    ok &= (det > 0.25) & (det < 4.0)
                    ok_np = ok.numpy() & inside(centre_new.numpy())
                    cut["realignment"] += int((~ok_np).sum())
                    keep = torch.from_numpy(ok_np)
                    ids, points = ids[ok_np], centre_new.numpy()[ok_np]
                    templates, affine = templates[keep], A[keep]
                    quality = correlation.numpy()[ok_np]
            # record what is alive here, then fill the gaps with new corners
            motions.append(float(moved) if index > 0 else 0.0)
            obs_track.append(ids.copy())
            obs_keyframe.append(np.full(ids.shape[0], keyframe))
            obs_pixel.append(points.copy())
            obs_quality.append(quality)
            mask = region.copy()
            for u, v in points:
                cv2.circle(mask, (int(round(u)), int(round(v))), int(options.spacing), 0, -1)
            room = int(options.max_corners) - ids.shape[0]
            fresh = np.zeros((0, 2))
            if room > 0:
                corners = cv2.goodFeaturesToTrack(
                    image, room, options.quality, float(options.spacing), mask=mask,
                    blockSize=max(3, half | 1), useHarrisDetector=False,
                )  # fmt: skip
                if corners is not None:
                    fresh = np.round(corners[:, 0].astype(np.float64))
                    fresh = fresh[inside(fresh)]
            if fresh.shape[0]:
                new_ids = np.arange(next_id, next_id + fresh.shape[0])
                next_id += fresh.shape[0]
                u, v = fresh[:, 0].astype(int), fresh[:, 1].astype(int)
                rows = np.arange(-half, half + 1)
                patches = image_t[(v[:, None, None] + rows[None, :, None]).clip(0, height - 1),
                                  (u[:, None, None] + rows[None, None, :]).clip(0, width - 1)]  # fmt: skip
                templates = torch.cat((templates, patches.reshape(fresh.shape[0], -1).double()))
                eye = torch.eye(2, dtype=torch.float64).expand(fresh.shape[0], 2, 2)
                affine = torch.cat((affine, eye))
                ids = np.concatenate((ids, new_ids))
                points = np.concatenate((points, fresh))
                obs_track.append(new_ids)
                obs_keyframe.append(np.full(new_ids.shape[0], keyframe))
                obs_pixel.append(fresh.copy())
                obs_quality.append(np.ones(fresh.shape[0]))
            keyframes.append(index)
            snapshots[len(keyframes) - 1] = image
            # keep the keyframe images near the middle of what has been seen so far
            middle = (len(keyframes) - 1) // 2
            for stale in [k for k in snapshots if k < middle]:
                del snapshots[stale]
            detected.append(int(fresh.shape[0]))
            alive_at.append(int(ids.shape[0]))
            at_keyframe = points.copy()
        previous = image
    track_ids = np.concatenate(obs_track) if obs_track else np.zeros(0, np.int64)
    _, renumbered = np.unique(track_ids, return_inverse=True)
    return Tracks(
        size=(width, height),
        frames=count,
        keyframes=np.asarray(keyframes),
        track=renumbered.astype(np.int64),
        keyframe=np.concatenate(obs_keyframe).astype(np.int64)
        if obs_keyframe
        else np.zeros(0, np.int64),
        pixel=np.concatenate(obs_pixel) if obs_pixel else np.zeros((0, 2)),
        quality=np.concatenate(obs_quality) if obs_quality else np.zeros(0),
        detected=np.asarray(detected),
        alive=np.asarray(alive_at),
        motion=np.asarray(motions),
        frame_motion=np.asarray(frame_motion),
        cut=cut,
        options=options,
        snapshot=snapshots.get((len(keyframes) - 1) // 2),
        snapshot_keyframe=(len(keyframes) - 1) // 2,
    )
