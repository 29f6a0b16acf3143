"""Rectification: remap maps for OpenCV, sampling grids for ``grid_sample``, image undistortion.

Every function here answers one question: for each pixel of a destination camera (a pinhole,
an equirectangular panorama, any model), which pixel of the source camera sees the same ray?
Destination pixels whose ray the source cannot see are marked invalid and pointed far outside
the source image, so ``cv2.remap`` (with ``BORDER_CONSTANT``) and ``grid_sample`` (with
``padding_mode="zeros"``) fill them with the border value instead of sampling a wrong place.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor

from .base import CameraModel
from .geometry import pixel_grid, pixel_planes, to_grid
from .imageplane import as_size, inside_image
from .models import Pinhole

__all__ = ["INVALID", "pinhole_for", "remap_grid", "remap_maps", "source_pixels", "undistort_image"]

#: The map value of destination pixels that see nothing: far enough outside any image that
#: every interpolation kernel of cv2.remap reads only the border.
INVALID = -1.0e4
"""The map value (-1e4) of destination pixels that see nothing: far outside any image, so
``cv2.remap`` with ``BORDER_CONSTANT`` fills them with the border value."""


def _rotation(
    R: Tensor | np.ndarray | None, dtype: torch.dtype, device: torch.device
) -> Tensor | None:
    if R is None:
        return None
    R = torch.as_tensor(R, dtype=dtype, device=device)
    if R.ndim < 2 or R.shape[-2:] != (3, 3):
        raise ValueError(f"R must be a rotation matrix of shape (*B, 3, 3), got {tuple(R.shape)}")
    identity = torch.eye(3, dtype=dtype, device=device)
    if not torch.allclose(R @ R.transpose(-1, -2), identity.expand_as(R), atol=1e-5):
        raise ValueError("R must be a rotation matrix (R R^T = I)")
    return R


def _common_batch(*shapes: torch.Size) -> torch.Size:
    """Batch shapes of cameras and rotations used together: each () or all of one length."""
    shapes = [s for s in shapes if len(s)]
    if not shapes:
        return torch.Size()
    if len({len(s) for s in shapes}) != 1:
        raise ValueError(
            f"camera and rotation batch shapes {[tuple(s) for s in shapes]} differ in length"
        )
    try:
        return torch.broadcast_shapes(*shapes)
    except RuntimeError:
        raise ValueError(
            f"camera and rotation batch shapes {[tuple(s) for s in shapes]} do not broadcast"
        ) from None


def source_pixels(
    src: CameraModel,
    dst: CameraModel,
    size: Sequence[int] | None = None,
    R: Tensor | np.ndarray | None = None,
) -> tuple[Tensor, Tensor]:
    """For every destination pixel, the source pixel that sees the same ray.

    Args:
        src: the camera the image was taken with (any model, batch ``()`` or ``(*B,)``).
        dst: the camera to render (any model), batch ``()`` or ``(*B,)``.
        size: destination ``(width, height)``; ``dst.size`` when omitted.
        R: ``(3, 3)`` or ``(*B, 3, 3)`` rotation from the source camera's frame to the
            destination's, as the ``R1``/``R2`` of ``cv2.stereoRectify``: a ray ``r`` of the
            destination is the ray ``R^T r`` of the source.

    Returns:
        ``(pixels, valid)``: ``(*B, H, W, 2)`` source pixel coordinates (pixel centres at
        integers) and the ``(*B, H, W)`` mask of destination pixels that the source sees: valid
        in both models and inside the source image when ``src.size`` is known. Invalid entries
        hold ``INVALID``.

    Example:
        >>> from unicam import DS, Pinhole
        >>> fisheye = DS(122.55, 121.79, 318.86, 235.74, xi=-0.0224, alpha=0.5629, size=(640, 480))
        >>> view = Pinhole(128., 128., 255.5, 255.5, size=(512, 512))
        >>> pixels, valid = source_pixels(fisheye, view)
        >>> pixels.shape, valid.float().mean().item() > 0.99
        (torch.Size([512, 512, 2]), True)
    """
    width, height = dst._image_size(size, "source_pixels")
    dtype = torch.promote_types(src.dtype, dst.dtype)
    device = dst.device
    rotation = _rotation(R, dtype, device)
    batch = _common_batch(
        src.batch_shape,
        dst.batch_shape,
        rotation.shape[:-2] if rotation is not None else torch.Size(),
    )
    grid = pixel_grid(height, width, dtype, device).reshape(*([1] * len(batch)), height, width, 2)
    rays, valid = dst.to(dtype).unproject(grid)
    if rotation is not None:
        rotation = rotation.reshape(
            *rotation.shape[:-2], *([1] * (rays.ndim - rotation.ndim + 1)), 3, 3
        )
        rays = (rotation.transpose(-1, -2) @ rays[..., None])[..., 0]
    rays = rays.expand(*batch, height, width, 3) if batch else rays
    pixels, src_valid = src.to(dtype).project(rays)
    valid = valid & src_valid
    if src.size is not None:
        valid = valid & src.in_image(pixels)
    pixels = torch.where(valid[..., None], pixels, torch.full_like(pixels, INVALID))
    return pixels, valid


def _plane_maps(
    src: CameraModel, dst: CameraModel, size: tuple[int, int], R: Tensor | None, mask: bool = True
) -> tuple[Tensor, Tensor, Tensor | None]:
    """``source_pixels`` for single cameras, written plane by plane for ``cv2.remap``.

    The same arithmetic as ``source_pixels``, but u, v, the ray's x, y, z and the maps stay
    separate contiguous planes instead of interleaved (H, W, 2|3) tensors: eagerly that saves
    the stack and unbind copies, and under torch.compile the whole map becomes one vectorised
    loop that reads nothing and writes the two float32 maps (and the mask if ``mask``).
    """
    width, height = size
    dtype, device = dst.dtype, dst.device
    # Compiled, one flat pixel index: inductor then fuses the whole map into a single loop,
    # where the (H, W) planes of expand split it in two (1.0 ms against 3.3 ms at 752 x 480).
    u, v = pixel_planes(height, width, dtype, device, flat=torch.compiler.is_compiling())
    x, y, z, valid = dst.unproject_planes(u, v)
    if R is not None:
        # A destination ray r is the source ray R^T r.
        x, y, z = (R[0, i] * x + R[1, i] * y + R[2, i] * z for i in range(3))
    map_x, map_y, src_valid = src.project_planes(x, y, z)
    valid = valid & src_valid
    if src.size is not None:
        valid = valid & inside_image(map_x, map_y, src.size)
    map_x = torch.where(valid, map_x, INVALID).to(torch.float32).reshape(height, width)
    map_y = torch.where(valid, map_y, INVALID).to(torch.float32).reshape(height, width)
    return map_x, map_y, valid.expand_as(u).reshape(height, width) if mask else None


_compiled_maps = None


def _fused_plane_maps(*args) -> tuple[Tensor, Tensor, Tensor | None]:
    """``_plane_maps`` through ``torch.compile``: one fused, vectorised loop over the image.
    The first call per (models, size) compiles for a few seconds; later calls reuse it, for
    any parameter values."""
    global _compiled_maps
    if _compiled_maps is None:
        _compiled_maps = torch.compile(_plane_maps, dynamic=False)
    return _compiled_maps(*args)


def remap_maps(
    src: CameraModel,
    dst: CameraModel,
    size: Sequence[int] | None = None,
    R: Tensor | np.ndarray | None = None,
    *,
    compile: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maps for ``cv2.remap(image, map_x, map_y, interpolation, borderMode=cv2.BORDER_CONSTANT)``.

    Computed in float64 (float32 with ``compile=True``) and returned as float32 arrays, absolute source pixels with pixel
    centres at integers, exactly what ``cv2.remap`` and ``cv2.initUndistortRectifyMap`` use.

    Args:
        src: the source camera (a single camera; it should carry its image size).
        dst: the destination camera (a single camera).
        size: destination ``(width, height)``; ``dst.size`` when omitted.
        R: optional ``(3, 3)`` rotation from the source frame to the destination frame
            (OpenCV's ``R1``/``R2``).
        compile: build the maps with a ``torch.compile``-fused kernel computed in float32
            (about 1e-4 px from the float64 maps, far below cv2.remap's 1/32 px interpolation
            grid; needs a C++ compiler for the CPU; the first call per models and size
            compiles for a few seconds).

    Returns:
        ``(map_x, map_y, valid)``: two ``(H, W)`` float32 arrays and the ``(H, W)`` bool mask;
        invalid pixels hold ``INVALID`` so that cv2.remap fills them with the border value.

    Example:
        >>> import cv2, numpy as np
        >>> from unicam import DS, Pinhole
        >>> fisheye = DS(122.55, 121.79, 318.86, 235.74, xi=-0.0224, alpha=0.5629, size=(640, 480))
        >>> map_x, map_y, valid = remap_maps(fisheye, Pinhole(128., 128., 255.5, 255.5), size=(512, 512))
        >>> image = np.zeros((480, 640), np.uint8)
        >>> cv2.remap(image, map_x, map_y, cv2.INTER_LINEAR).shape
        (512, 512)
    """
    for name, camera in (("src", src), ("dst", dst)):
        if camera.batch_shape:
            raise ValueError(
                f"remap_maps takes single cameras; {name} has batch shape {tuple(camera.batch_shape)}"
            )
    # The fused kernel computes in float32: its ~1e-4 px error is far below the 1/32 px grid
    # cv2.remap interpolates on; the eager path computes in float64.
    build, dtype = (_fused_plane_maps, torch.float32) if compile else (_plane_maps, torch.float64)
    size = dst._image_size(size, "remap_maps")
    rotation = _rotation(R, dtype, dst.device)
    if rotation is not None and rotation.shape != (3, 3):
        raise ValueError(f"remap_maps takes one rotation (3, 3), got {tuple(rotation.shape)}")
    # With the source's size known a valid pixel lies inside its image, so never at INVALID,
    # and the fused kernel leaves the mask out: inductor's CPU code stores bools slowly
    # (writing the mask took 2.5 of 3.5 ms at 752 x 480); it is then read off map_x.
    mask = src.size is None or not compile
    with torch.no_grad():
        map_x, map_y, valid = build(src.to(dtype), dst.to(dtype), size, rotation, mask)
    map_x, map_y = map_x.cpu().numpy(), map_y.cpu().numpy()
    return map_x, map_y, valid.cpu().numpy() if mask else map_x != INVALID


def remap_grid(
    src: CameraModel,
    dst: CameraModel,
    size: Sequence[int] | None = None,
    R: Tensor | np.ndarray | None = None,
    src_size: Sequence[int] | None = None,
) -> tuple[Tensor, Tensor]:
    """The rectification as a grid for ``grid_sample(image, grid, align_corners=False)``.

    Differentiable with respect to both cameras' parameters and batched like
    ``source_pixels``. Normalisation: ``x = (2 u + 1) / W_src - 1``.

    Args:
        src: the source camera, as for ``source_pixels``.
        dst: the destination camera.
        size: destination ``(width, height)``; ``dst.size`` when omitted.
        R: optional rotation from the source frame to the destination frame.
        src_size: the source image ``(width, height)``; ``src.size`` when omitted.

    Returns:
        ``(grid, valid)``: ``(*B, H, W, 2)`` normalised coordinates and the ``(*B, H, W)``
        mask; invalid entries hold ``unicam.geometry.OUTSIDE``, outside ``[-1, 1]``, so
        ``padding_mode="zeros"`` gives 0.

    Example:
        >>> import torch.nn.functional as F
        >>> from unicam import UCM, Pinhole
        >>> src = UCM(235.4, 245.1, 186.5, 132.6, 0.65, size=(384, 256))
        >>> grid, valid = remap_grid(src, Pinhole(150., 150., 191.5, 127.5, size=(384, 256)))
        >>> F.grid_sample(torch.rand(1, 3, 256, 384), grid[None], align_corners=False).shape
        torch.Size([1, 3, 256, 384])
    """
    width, height = src._image_size(src_size, "remap_grid")
    pixels, valid = source_pixels(src.with_size((width, height)), dst, size, R)
    return to_grid(pixels, valid, (width, height)), valid


def undistort_image(
    images: Tensor,
    src: CameraModel,
    dst: CameraModel,
    size: Sequence[int] | None = None,
    R: Tensor | np.ndarray | None = None,
    mode: str = "bilinear",
) -> tuple[Tensor, Tensor]:
    """Render ``images`` taken with ``src`` as ``dst`` would see them (batched, differentiable).

    Args:
        images: ``(B, C, H, W)`` or ``(C, H, W)`` floating images of the source camera.
        src: source camera, batch ``()``, ``(1,)`` or ``(B,)``; its size defaults to the images'.
        dst: destination camera, batch ``()``, ``(1,)`` or ``(B,)``.
        size: destination ``(width, height)``; ``dst.size`` when omitted.
        R: optional ``(3, 3)`` or ``(B, 3, 3)`` rotation from the source to the destination frame.
        mode: ``grid_sample`` interpolation, ``"bilinear"``, ``"nearest"`` or ``"bicubic"``.

    Returns:
        ``(images, valid)``: ``(B, C, H', W')`` rendered images, zero where invalid, and the
        ``(B, H', W')`` mask (without the batch dim for a ``(C, H, W)`` input).

    Example:
        >>> from unicam import DS, Pinhole
        >>> fisheye = DS(122.55, 121.79, 318.86, 235.74, xi=-0.0224, alpha=0.5629)
        >>> out, valid = undistort_image(torch.rand(2, 3, 480, 640), fisheye, Pinhole(128., 128., 255.5, 255.5), size=(512, 512))
        >>> out.shape, valid.shape
        (torch.Size([2, 3, 512, 512]), torch.Size([2, 512, 512]))
    """
    if (
        not isinstance(images, Tensor)
        or not images.is_floating_point()
        or images.ndim not in (3, 4)
    ):
        raise ValueError("images must be a floating tensor of shape (B, C, H, W) or (C, H, W)")
    single = images.ndim == 3
    if single:
        images = images[None]
    batch, _, height, width = images.shape
    if src.size is not None and src.size != (width, height):
        raise ValueError(
            f"images are {width} x {height} but the source camera's size is {src.size}"
        )
    grid, valid = remap_grid(src, dst, size, R, src_size=(width, height))
    if grid.ndim == 3:
        grid, valid = grid[None], valid[None]
    if grid.shape[0] not in (1, batch):
        raise ValueError(f"cameras of batch {grid.shape[0]} cannot render {batch} images")
    grid, valid = grid.expand(batch, *grid.shape[1:]), valid.expand(batch, *valid.shape[1:])
    out = torch.nn.functional.grid_sample(
        images, grid.to(images.dtype), mode=mode, padding_mode="zeros", align_corners=False
    )
    out = out * valid[:, None].to(out.dtype)
    return (out[0], valid[0]) if single else (out, valid)


def pinhole_for(
    src: CameraModel,
    size: Sequence[int] | None = None,
    *,
    fov: float | None = None,
    balance: float | None = None,
    max_angle: float = 80.0,
) -> Pinhole:
    """A pinhole destination for rectifying ``src``: by field of view or by balance.

    The pinhole has square pixels (``fx = fy``) and its principal point at the centre of its
    image.

    Args:
        src: the source camera (single, with its size unless ``size`` is given).
        size: the pinhole's ``(width, height)``; ``src.size`` when omitted.
        fov: the wanted horizontal field of view in degrees (below 180).
        balance: in [0, 1], as in ``cv2.fisheye.estimateNewCameraMatrixForUndistortRectify``:
            0 keeps no invalid pixels (the smallest focal length, the widest view, whose whole
            image the source sees), 1 keeps every source pixel within ``max_angle`` of the
            optical axis (the smallest focal length that contains them); in between the
            focal length is interpolated linearly.
        max_angle: for ``balance``, the largest angle from the axis in degrees a view may
            reach (a pinhole cannot show 90 degrees and beyond): it caps balance 0 for lenses
            that see everything a pinhole could (past 180 degrees), and sets balance 1.

    Returns:
        A ``Pinhole`` carrying ``size``.

    Example:
        >>> from unicam import DS
        >>> fisheye = DS(349.76, 348.72, 365.89, 249.33, xi=-0.241, alpha=0.567, size=(752, 480))
        >>> pinhole_for(fisheye, fov=90.0)
        Pinhole(fx=376, fy=376, cx=375.5, cy=239.5, size=(752, 480))
    """
    if src.batch_shape:
        raise ValueError("pinhole_for takes a single source camera")
    width, height = as_size(size) or src._image_size(None, "pinhole_for")
    cx, cy = (width - 1) / 2, (height - 1) / 2
    if (fov is None) == (balance is None):
        raise ValueError("pass exactly one of fov (degrees) or balance (0 to 1)")
    if fov is not None:
        if not 0 < fov < 180:
            raise ValueError(f"fov must be in (0, 180) degrees, got {fov}")
        focal = (width / 2) / math.tan(math.radians(fov) / 2)
        return Pinhole(focal, focal, cx, cy, size=(width, height), dtype=src.dtype)
    if not 0 <= balance <= 1:
        raise ValueError(f"balance must be in [0, 1], got {balance}")
    camera = src.detach().to(torch.float64)
    src_width, src_height = camera._image_size(None, "pinhole_for")
    # Largest focal length whose whole border the source sees (no invalid pixel): bisection on
    # the border of the destination, which is where an invalid pixel would first appear.
    border = _border(0.0, 0.0, width - 1.0, height - 1.0, max(width, height))  # outermost centres

    def sees_all(focal: float) -> bool:
        rays = torch.cat(
            (
                (border - border.new_tensor([cx, cy])) / focal,
                torch.ones(len(border), 1, dtype=torch.float64),
            ),
            1,
        )
        pixels, valid = camera.project(rays)
        return bool((valid & camera.in_image(pixels)).all())

    low, high = 1e-3 * width, 1e4 * width
    if not sees_all(high):
        raise ValueError("the source camera does not see the centre of the destination image")
    for _ in range(100):
        middle = math.sqrt(low * high)
        low, high = (low, middle) if sees_all(middle) else (middle, high)
    focal_inner = high * (1 + 1e-9)  # stay clear of the boundary the bisection converged on
    # A lens that sees every ray a pinhole can would let that go to zero: the corners of the
    # view stop at max_angle instead.
    half_diagonal = math.hypot(width / 2, height / 2)
    focal_inner = max(focal_inner, half_diagonal / math.tan(math.radians(max_angle)))
    # Smallest focal length that keeps every source border pixel within max_angle.
    rays, valid = camera.unproject(_border(-0.5, -0.5, src_width - 0.5, src_height - 0.5, 256))
    cos_limit = math.cos(math.radians(max_angle))
    angle_ok = valid & (rays[:, 2] > cos_limit * rays.norm(dim=-1))
    # Pixels beyond max_angle count as the point at max_angle in their direction.
    planar = rays[:, :2] / rays[:, 2:].clamp(min=1e-12)
    radius = planar.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    planar = torch.where(
        angle_ok[:, None], planar, planar / radius * math.tan(math.radians(max_angle))
    )
    planar = planar[valid]
    if len(planar):
        extent = planar.abs().amax(0).clamp(min=1e-12)
        focal_outer = min((width / 2) / float(extent[0]), (height / 2) / float(extent[1]))
    else:  # the image border lies outside a fisheye circle: fit the max_angle circle
        focal_outer = min(width, height) / 2 / math.tan(math.radians(max_angle))
    focal = (1 - balance) * focal_inner + balance * focal_outer
    return Pinhole(focal, focal, cx, cy, size=(width, height), dtype=src.dtype)


def _border(left: float, top: float, right: float, bottom: float, per_side: int) -> Tensor:
    """``4 * per_side`` pixel positions along the edges of a rectangle."""
    t = torch.linspace(0.0, 1.0, per_side, dtype=torch.float64)
    xs, ys = left + (right - left) * t, top + (bottom - top) * t
    return torch.cat(
        (
            torch.stack((xs, torch.full_like(xs, top)), 1),
            torch.stack((xs, torch.full_like(xs, bottom)), 1),
            torch.stack((torch.full_like(ys, left), ys), 1),
            torch.stack((torch.full_like(ys, right), ys), 1),
        )
    )
