"""Procedural textured scenes rendered through any camera model, for tests and demos.

The scene is a closed room (an axis-aligned box seen from inside) with a few boxes standing in
it. Every surface carries a solid texture: a sum of 3D sinusoids over several octaves, so it is
band-limited by construction and gives photometric gradients at every scale. Frames are ray
cast: the camera unprojects a supersampled pixel grid, the rays meet the boxes analytically
(slab test), and the texture is evaluated at the hit points. Supersampling (``supersample=4``:
4 x 4 rays per pixel) matters: point-sampled frames alias, and an aliased frame biases the
intrinsics a photometric loss recovers.

The camera moves along a smooth 6-DoF trajectory that turns about all three axes (intrinsics
are identifiable from rotation, much less from translation alone), deterministic from a seed.
``render_sequence`` returns the images, range depth, poses ``T_world_cam`` and validity masks;
``write_euroc`` writes a sequence in EuRoC's ASL layout so a data reader can be tested on real
files. Nothing here needs anything beyond torch and the standard library.

Example:
    >>> from unicam import UCM
    >>> from unicam.synthetic import render_sequence
    >>> cam = UCM(60.0, 60.0, 47.5, 31.5, alpha=0.6, size=(96, 64))
    >>> seq = render_sequence(cam, frames=3, seed=0, supersample=2)
    >>> seq.images.shape, seq.depth.shape, seq.poses.shape, seq.valid.dtype
    (torch.Size([3, 1, 64, 96]), torch.Size([3, 1, 64, 96]), torch.Size([3, 4, 4]), torch.bool)
"""

from __future__ import annotations

import math
import os
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from .base import CameraModel
from .geometry import pixel_grid, so3_exp
from .imageplane import as_size

__all__ = [
    "Room",
    "SyntheticSequence",
    "reference_camera",
    "render",
    "render_sequence",
    "trajectory",
    "trajectory_at",
    "exposure_offsets",
    "add_noise",
    "write_euroc",
    "write_png",
]

# EuRoC cam0 (752 x 480) reference calibrations of the design notes: realistic synthetic truths.
_REFERENCE = {
    "pinhole": (458.654, 457.296, 367.215, 248.375),
    "ucm": (235.4 * 752 / 384, 245.1 * 480 / 256, 186.5 * 752 / 384, 132.6 * 480 / 256, 0.650),
    "eucm": (460.76484651566468, 459.4051018049483, 365.8937161309615, 249.33499869752445)
    + (0.5903365915227143, 1.127468196965374),
    "ds": (349.7560023050409, 348.72454229977037, 365.89440762590149, 249.32995565708704)
    + (-0.2409573942178872, 0.566996899163044),
}


def reference_camera(model: str, size: Sequence[int] = (752, 480)) -> CameraModel:
    """A realistic ground-truth camera: the EuRoC cam0 calibration of ``model``, resized.

    Pinhole is EuRoC's own (distortion dropped), EUCM and DS are Basalt's, UCM is Fang et al.'s
    learned one (resized from 384 x 256). ``model`` is a name of the registry.

    Example:
        >>> reference_camera("ds", (384, 256)).size
        (384, 256)
    """
    from .models import get_model

    cls = get_model(model)
    if cls.name not in _REFERENCE:
        raise ValueError(f"no reference camera for {model!r}; expected one of {sorted(_REFERENCE)}")
    camera = cls(*_REFERENCE[cls.name], size=(752, 480), dtype=torch.float64)
    return camera.resize(as_size(size))


# ---------------------------------------------------------------------------------------------
# the scene


@dataclass
class Room:
    """A room of half-extent ``half`` (centred at the origin) with boxes and a solid texture.

    Build one with ``Room.generate(seed)``. Attributes are float64 tensors:
    ``boxes_low``/``boxes_high`` ``(M, 3)`` corners, ``offsets`` ``(M + 1, 3)`` texture shifts
    per surface (room first), ``waves`` ``(K, 3)`` wave vectors (radians per metre), ``phases``
    and ``amplitudes`` ``(K,)``, ``light`` ``(3,)`` a unit direction for shading.

    Example:
        >>> room = Room.generate(seed=3)
        >>> room.boxes_low.shape, room.waves.shape, room.half.tolist()
        (torch.Size([5, 3]), torch.Size([30, 3]), [4.0, 2.5, 4.0])
    """

    half: Tensor
    boxes_low: Tensor
    boxes_high: Tensor
    offsets: Tensor
    waves: Tensor
    phases: Tensor
    amplitudes: Tensor
    light: Tensor

    @classmethod
    def generate(
        cls,
        seed: int = 0,
        *,
        half: Sequence[float] = (4.0, 2.5, 4.0),
        boxes: int = 5,
        octaves: int = 5,
        per_octave: int = 6,
        lowest: float = 0.3,
        highest: float = 5.0,
        clear: float = 1.4,
    ) -> Room:
        """A random room, the same for the same arguments.

        Args:
            seed: the random seed.
            half: the room's half-extent in metres (x, y, z); y is vertical.
            boxes: how many boxes stand in the room (kept ``clear`` metres from its centre).
            octaves: texture octaves between ``lowest`` and ``highest`` cycles per metre.
            per_octave: sinusoids per octave, each with a random direction and phase.
            lowest: the lowest texture frequency, cycles per metre.
            highest: the highest texture frequency, cycles per metre (the band limit).
            clear: radius around the centre that no box enters (where cameras move).
        """
        g = torch.Generator().manual_seed(int(seed))
        f64 = torch.float64
        half_t = torch.tensor(half, dtype=f64)
        lows, highs = [], []
        while len(lows) < boxes:
            size = 0.35 + 0.6 * torch.rand(3, generator=g, dtype=f64)
            centre = (2 * torch.rand(3, generator=g, dtype=f64) - 1) * (half_t - size)
            # The boxes stand on the floor (y = +half: y points down, as in the camera).
            centre[1] = half_t[1] - size[1]
            low, high = centre - size, centre + size
            nearest = torch.clamp(torch.zeros(3, dtype=f64), low, high)
            if nearest.norm() > clear:
                lows.append(low)
                highs.append(high)
        k = octaves * per_octave
        frequency = lowest * (highest / lowest) ** (torch.arange(k, dtype=f64) / max(k - 1, 1))
        direction = torch.randn(k, 3, generator=g, dtype=f64)
        direction = direction / direction.norm(dim=-1, keepdim=True)
        waves = 2 * math.pi * frequency[:, None] * direction
        phases = 2 * math.pi * torch.rand(k, generator=g, dtype=f64)
        # Amplitude ~ 1 / sqrt(frequency): every octave contributes, the fine ones a little less.
        amplitudes = frequency.rsqrt()
        amplitudes = amplitudes / torch.sqrt((amplitudes**2).sum() / 2)  # unit std
        offsets = 10 * torch.randn(boxes + 1, 3, generator=g, dtype=f64)
        light = torch.tensor([0.4, -0.8, 0.3], dtype=f64)
        empty = torch.zeros(0, 3, dtype=f64)
        return cls(
            half=half_t,
            boxes_low=torch.stack(lows) if lows else empty,
            boxes_high=torch.stack(highs) if highs else empty,
            offsets=offsets,
            waves=waves,
            phases=phases,
            amplitudes=amplitudes,
            light=light / light.norm(),
        )

    def intersect(self, origin: Tensor, rays: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Where rays from ``origin`` ``(3,)`` along ``rays`` ``(N, 3)`` first meet a surface.

        Returns ``(distance (N,), surface (N,) long: 0 the room, m + 1 box m, shading (N,))``,
        where shading is ``|normal . light|``. Every ray from inside the room meets something.
        """
        dtype = rays.dtype
        o = origin.to(dtype).tolist()
        tiny = 1e-12
        # One contiguous (N,) tensor per axis: much faster than reducing over a last dim of 3.
        inverse = [
            1.0 / torch.where(c.abs() < tiny, torch.full_like(c, tiny), c) for c in rays.unbind(-1)
        ]
        half = self.half.tolist()
        light = self.light.abs().tolist()
        # The room from inside: the exit distance of the slab test.
        distance, lit = None, None
        for axis in range(3):
            t_far = torch.maximum(
                (half[axis] - o[axis]) * inverse[axis], (-half[axis] - o[axis]) * inverse[axis]
            )
            if distance is None:
                distance, lit = t_far, torch.full_like(t_far, light[axis])
            else:
                closer = t_far < distance
                distance = torch.minimum(t_far, distance)
                lit = torch.where(closer, light[axis], lit)
        surface = torch.zeros(rays.shape[0], dtype=torch.long, device=rays.device)
        for m, (low, high) in enumerate(
            zip(self.boxes_low.tolist(), self.boxes_high.tolist(), strict=True)
        ):
            near = far = near_lit = None
            for axis in range(3):
                t1 = (low[axis] - o[axis]) * inverse[axis]
                t2 = (high[axis] - o[axis]) * inverse[axis]
                entry, leave = torch.minimum(t1, t2), torch.maximum(t1, t2)
                if near is None:
                    near, far, near_lit = entry, leave, torch.full_like(entry, light[axis])
                else:
                    later = entry > near
                    near = torch.maximum(entry, near)
                    far = torch.minimum(leave, far)
                    near_lit = torch.where(later, light[axis], near_lit)
            hit = (near <= far) & (near > 0) & (near < distance)
            distance = torch.where(hit, near, distance)
            surface = torch.where(hit, m + 1, surface)
            lit = torch.where(hit, near_lit, lit)
        return distance, surface, lit

    def shade(self, points: Tensor, surface: Tensor, lit: Tensor) -> Tensor:
        """Intensity in [0, 1] of surface points ``(N, 3)``: solid texture times shading."""
        dtype = points.dtype
        # w . (p + offset_s) + phase = w . p + (w . offset_s + phase): a per-surface phase.
        phase = self.offsets @ self.waves.T + self.phases  # (M + 1, K)
        texture = points @ self.waves.to(dtype).T
        texture += phase.to(dtype)[surface]
        texture = torch.sin_(texture) @ self.amplitudes.to(dtype)
        lambert = 0.65 + 0.35 * lit
        return (0.5 + 0.17 * texture * lambert + 0.25 * (lambert - 0.8)).clamp(0.0, 1.0)


# ---------------------------------------------------------------------------------------------
# the trajectory


def trajectory(
    frames: int,
    seed: int = 0,
    *,
    rotation: float = 0.035,
    translation: float = 0.03,
    dtype: torch.dtype = torch.float64,
) -> Tensor:
    """A smooth 6-DoF camera trajectory ``T_world_cam`` ``(frames, 4, 4)``.

    The camera turns steadily about the vertical axis while wobbling about all three axes, and
    moves along a smooth closed curve near the room's centre (within about 0.8 m).

    Args:
        frames: the number of poses.
        seed: the random seed (phases and rates).
        rotation: about the largest rotation between consecutive frames, radians.
        translation: about the largest translation between consecutive frames, metres.
        dtype: of the result.

    Example:
        >>> poses = trajectory(10, seed=1)
        >>> poses.shape
        torch.Size([10, 4, 4])
    """
    if frames < 1:
        raise ValueError(f"frames must be at least 1, got {frames}")
    times = torch.arange(frames, dtype=torch.float64)
    return trajectory_at(times, seed, rotation=rotation, translation=translation, dtype=dtype)


def trajectory_at(
    times: Tensor,
    seed: int = 0,
    *,
    rotation: float = 0.035,
    translation: float = 0.03,
    dtype: torch.dtype = torch.float64,
) -> Tensor:
    """The trajectory of ``trajectory`` at real-valued frame times ``(*T,)``: ``(*T, 4, 4)``.

    Frame ``i`` of ``trajectory(frames, seed)`` is time ``i``; times in between are the
    camera's poses between frames (what a frame sees while its shutter is open).

    Example:
        >>> between = trajectory_at(torch.tensor([2.0, 2.5, 3.0]), seed=1)
        >>> torch.equal(between[[0, 2]], trajectory(4, seed=1)[2:])
        True
    """
    g = torch.Generator().manual_seed(int(seed) + 7919)
    f64 = torch.float64
    t = torch.as_tensor(times, dtype=f64)
    shape = t.shape
    t = t.reshape(-1)
    # Wobble about x, y, z: amplitude A, angular rate w with A w ~ rotation / 2 per frame.
    amplitude = torch.tensor([0.35, 0.3, 0.25], dtype=f64)
    rate = rotation / 2 / amplitude * (0.8 + 0.4 * torch.rand(3, generator=g, dtype=f64))
    phase = 2 * math.pi * torch.rand(3, generator=g, dtype=f64)
    wobble = amplitude * torch.sin(rate * t[:, None] + phase)
    yaw = 2 * math.pi * torch.rand((), generator=g, dtype=f64) + (rotation / 2) * t
    zero = torch.zeros_like(yaw)
    R = so3_exp(torch.stack((zero, yaw, zero), -1)) @ so3_exp(wobble)
    radius = torch.tensor([0.8, 0.3, 0.8], dtype=f64)
    rate = translation / radius * (0.6 + 0.3 * torch.rand(3, generator=g, dtype=f64))
    phase = 2 * math.pi * torch.rand(3, generator=g, dtype=f64)
    position = radius * torch.sin(rate * t[:, None] + phase)
    T = torch.eye(4, dtype=f64).repeat(t.shape[0], 1, 1)
    T[:, :3, :3] = R
    T[:, :3, 3] = position
    return T.reshape(*shape, 4, 4).to(dtype)


# ---------------------------------------------------------------------------------------------
# rendering


_CHUNK = 16384


def _subpixel_grid(size: tuple[int, int], supersample: int, dtype, device) -> Tensor:
    """Pixel coordinates ``(H, W, s * s, 2)`` of s x s samples spread evenly over each pixel."""
    width, height = size
    offsets = (torch.arange(supersample, dtype=dtype, device=device) + 0.5) / supersample - 0.5
    oy, ox = torch.meshgrid(offsets, offsets, indexing="ij")
    sub = torch.stack((ox.reshape(-1), oy.reshape(-1)), -1)
    return pixel_grid(height, width, dtype, device)[:, :, None, :] + sub


def render(
    camera: CameraModel,
    T_world_cam: Tensor,
    room: Room | None = None,
    *,
    size: Sequence[int] | None = None,
    supersample: int = 4,
    sample_poses: Tensor | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Render frames of ``room`` through ``camera`` from poses ``T_world_cam`` ``(N, 4, 4)``.

    Args:
        camera: a single camera (any model); its size is used unless ``size`` is given.
        T_world_cam: ``(N, 4, 4)`` (or ``(4, 4)``) poses mapping camera points to the world.
        room: the scene; ``Room.generate(0)`` when omitted.
        size: image ``(width, height)``.
        supersample: s x s rays per pixel, averaged (1 point-samples, which aliases).
        sample_poses: optional ``(N, s * s, 4, 4)`` (or ``(s * s, 4, 4)``): a pose for each of
            a pixel's s x s samples (row by row), for motion blur: the camera's poses while the
            shutter is open. The image is then cast from these, the depth still from
            ``T_world_cam``. ``render_sequence(blur=...)`` makes them.

    Returns:
        ``(images (N, 1, H, W) in [0, 1], range depth (N, 1, H, W), valid (N, 1, H, W) bool)``,
        float32. A pixel is valid where the camera unprojects every one of its samples;
        invalid pixels hold 0 in image and depth. Depth is the distance along the ray through
        the pixel centre.

    Example:
        >>> from unicam import UCM
        >>> cam = UCM(30.0, 30.0, 23.5, 15.5, alpha=0.6, size=(48, 32))
        >>> images, depth, valid = render(cam, trajectory(2), supersample=2)
        >>> images.shape, bool(depth[valid].min() > 0)
        (torch.Size([2, 1, 32, 48]), True)
    """
    if camera.batch_shape != ():
        raise ValueError(f"render takes a single camera, got batch {tuple(camera.batch_shape)}")
    size = as_size(size) or camera.size
    if size is None:
        raise ValueError("render needs the image size: pass size=(width, height) or set it")
    if supersample < 1:
        raise ValueError(f"supersample must be a positive integer, got {supersample}")
    room = room if room is not None else Room.generate(0)
    single = T_world_cam.ndim == 2
    poses = T_world_cam[None] if single else T_world_cam
    if poses.shape[-2:] != (4, 4):
        raise ValueError(f"T_world_cam must have shape (N, 4, 4), got {tuple(T_world_cam.shape)}")
    samples = supersample * supersample
    if sample_poses is not None:
        sample_poses = sample_poses[None] if single else sample_poses
        if sample_poses.shape != (poses.shape[0], samples, 4, 4):
            raise ValueError(
                f"sample_poses must have shape ({poses.shape[0]}, {samples}, 4, 4) for "
                f"supersample {supersample}, got {tuple(sample_poses.shape)}"
            )
    width, height = size
    dtype = torch.float32
    cam = camera.detach().to(torch.float64)
    grid = _subpixel_grid(size, supersample, torch.float64, cam.device)
    centres = grid.mean(-2)
    sub_rays, sub_valid = cam.unproject(grid)
    centre_rays, centre_valid = cam.unproject(centres)
    pixel_valid = sub_valid.all(-1) & centre_valid
    sub_rays, centre_rays = sub_rays.to(dtype), centre_rays.to(dtype)
    images, depths = [], []
    flat_sub, flat_centre = sub_rays.reshape(-1, 3), centre_rays.reshape(-1, 3)
    for index, T in enumerate(poses.to(torch.float64)):
        R, origin = T[:3, :3].to(dtype), T[:3, 3].to(dtype)
        values, distances = [], []
        if sample_poses is None:
            # Small chunks: tensors that stay in the cache and in the allocator's reused blocks
            # run an order of magnitude faster on a CPU than whole-image ones.
            step = _CHUNK // samples * samples
            for start in range(0, flat_sub.shape[0], step):
                world = flat_sub[start : start + step] @ R.T
                distance, surface, lit = room.intersect(origin, world)
                values.append(room.shade(origin + world * distance[:, None], surface, lit))
            value = torch.cat(values).reshape(height, width, samples)
        else:
            value = _cast_per_sample(room, sub_rays, sample_poses[index].to(torch.float64))
        for start in range(0, flat_centre.shape[0], _CHUNK):
            distances.append(room.intersect(origin, flat_centre[start : start + _CHUNK] @ R.T)[0])
        value = (value * sub_valid.to(dtype)).mean(-1)
        distance = torch.cat(distances).reshape(height, width)
        images.append(torch.where(pixel_valid, value, 0.0))
        depths.append(torch.where(pixel_valid, distance, 0.0))
    images = torch.stack(images)[:, None]
    depths = torch.stack(depths)[:, None]
    valid = pixel_valid.expand(poses.shape[0], height, width)[:, None].clone()
    if single:
        return images[0], depths[0], valid[0]
    return images, depths, valid


def _cast_per_sample(room: Room, sub_rays: Tensor, poses: Tensor) -> Tensor:
    """The intensities ``(H, W, S)`` of sub-pixel rays ``(H, W, S, 3)``, sample ``j`` of every
    pixel cast from pose ``poses[j]`` ``(S, 4, 4)``."""
    height, width, samples, _ = sub_rays.shape
    dtype = sub_rays.dtype
    value = sub_rays.new_empty(height, width, samples)
    for j in range(samples):
        R, origin = poses[j, :3, :3].to(dtype), poses[j, :3, 3].to(dtype)
        rays = sub_rays[:, :, j].reshape(-1, 3)
        column = []
        for start in range(0, rays.shape[0], _CHUNK):
            world = rays[start : start + _CHUNK] @ R.T
            distance, surface, lit = room.intersect(origin, world)
            column.append(room.shade(origin + world * distance[:, None], surface, lit))
        value[:, :, j] = torch.cat(column).reshape(height, width)
    return value


def exposure_offsets(supersample: int, blur: float) -> Tensor:
    """The time of each of a pixel's ``s x s`` samples within a shutter open ``blur`` frame
    intervals, in frames from the frame's own time: ``(s * s,)`` float64.

    The times are evenly spread over ``[-blur / 2, blur / 2]`` and dealt to the samples in a
    fixed shuffled order, so that a sample's time does not follow its position in the pixel
    (which would shear the blur along the pixel grid).

    Example:
        >>> exposure_offsets(2, 0.4).sort().values
        tensor([-0.1500, -0.0500,  0.0500,  0.1500], dtype=torch.float64)
    """
    if not (math.isfinite(blur) and blur >= 0):
        raise ValueError(f"blur must be a finite number >= 0 (frame intervals), got {blur!r}")
    count = supersample * supersample
    order = torch.randperm(count, generator=torch.Generator().manual_seed(count))
    return ((order.to(torch.float64) + 0.5) / count - 0.5) * blur


def _check_noise(sigma: float) -> None:
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"noise must be a finite standard deviation >= 0, got {sigma!r}")


def add_noise(images: Tensor, sigma: float, seed: int = 0, valid: Tensor | None = None) -> Tensor:
    """``images`` ``(N, 1, H, W)`` in [0, 1] with seeded Gaussian noise of standard deviation
    ``sigma`` added (where ``valid``, if given) and the result clipped to [0, 1].

    The same arguments give the same noise; ``render_sequence(noise=sigma)`` uses it with the
    sequence's seed, so noise can also be added later to frames rendered without it.

    Example:
        >>> flat = torch.full((2, 1, 64, 64), 0.5)
        >>> round(float((add_noise(flat, 2 / 255, seed=1) - flat).std() * 255), 1)
        2.0
    """
    _check_noise(sigma)
    g = torch.Generator().manual_seed(int(seed) + 104729)
    grain = torch.randn(images.shape, generator=g, dtype=images.dtype) * sigma
    noisy = (images + grain).clamp(0.0, 1.0)
    return noisy if valid is None else torch.where(valid, noisy, images)


@dataclass
class SyntheticSequence:
    """A rendered sequence: what ``render_sequence`` returns.

    Attributes:
        camera: the ground-truth camera (carrying the image size).
        images: ``(N, 1, H, W)`` float32 grey frames in [0, 1].
        depth: ``(N, 1, H, W)`` range depth (distance along the ray), 0 where invalid.
        valid: ``(N, 1, H, W)`` bool, where the camera sees (every frame the same).
        poses: ``(N, 4, 4)`` float64 ``T_world_cam``.
        timestamps: ``N`` integer timestamps in nanoseconds (20 Hz, as EuRoC).
        seed: the seed it was made from.

    Example:
        >>> from unicam import DS
        >>> cam = DS(60.0, 60.0, 47.5, 31.5, xi=-0.2, alpha=0.57, size=(96, 64))
        >>> seq = render_sequence(cam, frames=3, supersample=1)
        >>> seq.relative_pose(0, 1).shape, seq.timestamps[1] - seq.timestamps[0]
        (torch.Size([4, 4]), 50000000)
    """

    camera: CameraModel
    images: Tensor
    depth: Tensor
    valid: Tensor
    poses: Tensor
    timestamps: list[int] = field(default_factory=list)
    seed: int = 0

    def relative_pose(self, source: int, target: int) -> Tensor:
        """``T_src_tgt`` ``(4, 4)``: maps points of frame ``target`` into frame ``source``."""
        return torch.linalg.inv(self.poses[source]) @ self.poses[target]


def render_sequence(
    camera: CameraModel,
    frames: int = 32,
    seed: int = 0,
    *,
    size: Sequence[int] | None = None,
    supersample: int = 4,
    rotation: float = 0.035,
    translation: float = 0.03,
    room: Room | None = None,
    blur: float = 0.0,
    noise: float = 0.0,
) -> SyntheticSequence:
    """Render ``frames`` frames of the seeded room along the seeded trajectory.

    The same arguments give the same sequence bit for bit. ``size`` defaults to the camera's;
    when given and different, the camera is resized to it (a resize, not a crop).

    Motion blur (``blur > 0``) opens the shutter for ``blur`` frame intervals centred on each
    frame's time: each of a pixel's ``supersample**2`` rays is cast from the camera's pose at
    its own time within the exposure (``exposure_offsets``), so blur costs no extra rays
    (and is as smooth as there are samples: use ``supersample >= 3`` for a long exposure). The
    poses returned are those at the middle of the exposure. Noise (``noise > 0``) adds
    seeded Gaussian noise of that standard deviation to the intensities (then clipped to
    [0, 1]), as a sensor's read noise; ``2 / 255`` is about two grey levels of an 8-bit image.

    Args:
        camera: the ground-truth camera (single, any model).
        frames: sequence length.
        seed: seeds the room (unless ``room`` is given) and the trajectory.
        size: image ``(width, height)``.
        supersample: rays per pixel along each axis (see ``render``).
        rotation: about the largest rotation between consecutive frames, radians.
        translation: about the largest translation between consecutive frames, metres.
        room: the scene, instead of ``Room.generate(seed)``.
        blur: the exposure in frame intervals (0: none; 0.5: the shutter is open half of the
            time between frames).
        noise: standard deviation of additive Gaussian image noise, in intensity units.

    Example:
        >>> from unicam.synthetic import reference_camera
        >>> seq = render_sequence(reference_camera("eucm"), frames=2, size=(94, 60), supersample=1)
        >>> seq.camera.size, seq.images.shape, seq.poses.dtype
        ((94, 60), torch.Size([2, 1, 60, 94]), torch.float64)
    """
    size = as_size(size)
    if size is not None and camera.size is not None and size != camera.size:
        camera = camera.resize(size)
    elif size is not None:
        camera = camera.with_size(size)
    if camera.size is None:
        raise ValueError("render_sequence needs the image size: pass size= or set it")
    room = room if room is not None else Room.generate(seed)
    _check_noise(noise)
    poses = trajectory(frames, seed, rotation=rotation, translation=translation)
    sample_poses = None
    if blur:
        times = torch.arange(frames, dtype=torch.float64)[:, None]
        times = times + exposure_offsets(supersample, blur)
        sample_poses = trajectory_at(times, seed, rotation=rotation, translation=translation)
    images, depth, valid = render(
        camera, poses, room, supersample=supersample, sample_poses=sample_poses
    )
    if noise:
        images = add_noise(images, noise, seed, valid)
    start = 1_400_000_000_000_000_000
    timestamps = [start + i * 50_000_000 for i in range(frames)]
    return SyntheticSequence(camera, images, depth, valid, poses, timestamps, int(seed))


# ---------------------------------------------------------------------------------------------
# writing: EuRoC ASL layout


def write_png(path: str | os.PathLike, image: Tensor) -> None:
    """Write a grey image ``(H, W)`` (float in [0, 1], or uint8) as an 8-bit PNG.

    A minimal writer on ``zlib`` so that writing sequences needs no imaging library.

    Example:
        >>> import os, tempfile
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     write_png(os.path.join(folder, "ramp.png"), torch.linspace(0, 1, 64).expand(8, 64))
        ...     with open(os.path.join(folder, "ramp.png"), "rb") as file:
        ...         file.read(8)
        b'\\x89PNG\\r\\n\\x1a\\n'
    """
    if image.ndim == 3 and image.shape[0] == 1:
        image = image[0]
    if image.ndim != 2:
        raise ValueError(f"image must have shape (H, W), got {tuple(image.shape)}")
    if image.dtype != torch.uint8:
        image = (image.detach().float().clamp(0, 1) * 255).round().to(torch.uint8)
    height, width = image.shape
    rows = torch.cat((torch.zeros(height, 1, dtype=torch.uint8), image.cpu()), 1)
    raw = rows.contiguous().numpy().tobytes()

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
    data += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    with open(path, "wb") as file:
        file.write(data)


def write_euroc(sequence: SyntheticSequence, root: str | os.PathLike, camera: str = "cam0") -> str:
    """Write a sequence in EuRoC's ASL layout under ``root``; returns ``root``.

    Writes ``root/mav0/<camera>/data/<timestamp>.png`` (8-bit grey) and
    ``root/mav0/<camera>/data.csv`` (``#timestamp [ns],filename``) as EuRoC does, and the
    ground truth next to them: ``root/mav0/<camera>/calibration.json`` (the camera, unicam
    JSON) and ``root/mav0/<camera>/T_world_cam.csv`` (timestamp and the 12 values of the
    top 3 x 4 of each pose, row by row).

    Example:
        >>> import os, tempfile
        >>> from unicam import io
        >>> seq = render_sequence(reference_camera("ds", (47, 30)), frames=2, supersample=1)
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     root = write_euroc(seq, folder)
        ...     print(sorted(os.listdir(os.path.join(root, "mav0", "cam0"))))
        ...     print(io.load(os.path.join(root, "mav0", "cam0", "calibration.json")).size)
        ['T_world_cam.csv', 'calibration.json', 'data', 'data.csv']
        (47, 30)
    """
    from . import io

    folder = os.path.join(os.fspath(root), "mav0", camera)
    data = os.path.join(folder, "data")
    os.makedirs(data, exist_ok=True)
    lines = ["#timestamp [ns],filename"]
    poses = ["#timestamp [ns]," + ",".join(f"T{r}{c}" for r in range(3) for c in range(4))]
    for index, stamp in enumerate(sequence.timestamps):
        name = f"{stamp}.png"
        write_png(os.path.join(data, name), sequence.images[index, 0])
        lines.append(f"{stamp},{name}")
        values = sequence.poses[index, :3].reshape(-1).tolist()
        poses.append(f"{stamp}," + ",".join(repr(float(v)) for v in values))
    with open(os.path.join(folder, "data.csv"), "w") as file:
        file.write("\n".join(lines) + "\n")
    with open(os.path.join(folder, "T_world_cam.csv"), "w") as file:
        file.write("\n".join(poses) + "\n")
    io.save(os.path.join(folder, "calibration.json"), sequence.camera.detach().to("cpu"))
    return os.fspath(root)
