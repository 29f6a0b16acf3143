"""View synthesis: depth + pose + cameras -> the sampling grid that warps a source image.

For every pixel of the target image, its depth lifts it to a 3D point in the target camera,
the relative pose moves the point into the source camera's frame and the source camera
projects it. The result is a grid for ``torch.nn.functional.grid_sample`` with
``align_corners=False`` (``x_norm = (2 u + 1) / W - 1``) and a mask of the pixels where the
warp means something: both cameras' model validity, a positive depth, and a source pixel
inside the source image. Both cameras may be any model and either may be batched; gradients
are finite everywhere (invalid pixels are computed on safe values and masked), so the warp can
sit inside a loss that learns depth, pose and intrinsics together.

Example:
    >>> import torch
    >>> from unicam import UCM
    >>> from unicam.warp import synthesize
    >>> cam = UCM(60.0, 60.0, 47.5, 31.5, alpha=0.6, size=(96, 64))
    >>> depth = torch.full((2, 1, 64, 96), 3.0)
    >>> pose = torch.eye(4).expand(2, 4, 4)
    >>> image = torch.rand(2, 3, 64, 96)
    >>> warped, valid = synthesize(image, depth, pose, cam, cam, kind="range")
    >>> torch.allclose(warped[valid.expand_as(warped)], image[valid.expand_as(image)], atol=1e-4)
    True
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor

from .base import CameraModel
from .geometry import OUTSIDE, pixel_grid, to_grid
from .imageplane import as_size

__all__ = ["OUTSIDE", "pixel_grid", "synthesize", "warp_grid"]


def _batch_pixels(camera: CameraModel, pixels: Tensor) -> Tensor:
    # A batched camera (B,) takes (1, H, W, 2) pixels shared by the batch; a single one (H, W, 2).
    if len(camera.batch_shape) > 1:
        raise ValueError(
            f"cameras must be single or have batch shape (B,), got {tuple(camera.batch_shape)}"
        )
    return pixels[None] if camera.batch_shape else pixels


def warp_grid(
    depth: Tensor,
    T_src_tgt: Tensor,
    target: CameraModel,
    source: CameraModel,
    *,
    kind: str = "z",
    source_size: Sequence[int] | None = None,
    min_depth: float = 1e-3,
) -> tuple[Tensor, Tensor]:
    """The sampling grid that brings a source image onto the target view.

    Args:
        depth: ``(B, 1, H, W)`` target depth, z-depth or range (``kind``).
        T_src_tgt: ``(B, 4, 4)`` (or ``(4, 4)``) pose mapping target-frame points into the
            source frame.
        target: the target camera, single or batch ``(B,)``.
        source: the source camera, single or batch ``(B,)``.
        kind: ``"z"`` or ``"range"``; range is the only one valid for rays at or past 90
            degrees off the axis.
        source_size: the source image ``(width, height)``; the source camera's size, else the
            target image's ``(W, H)``.
        min_depth: depths at or below this are invalid.

    Returns:
        ``(grid (B, H, W, 2), valid (B, 1, H, W) bool)``. ``grid`` is normalised for
        ``grid_sample(..., align_corners=False)``; invalid pixels point outside the image.

    Example:
        With the identity pose every pixel samples itself: ``x_norm = (2 u + 1) / W - 1``.

        >>> from unicam import DS
        >>> cam = DS(60.0, 60.0, 47.5, 31.5, xi=-0.2, alpha=0.57, size=(96, 64))
        >>> grid, valid = warp_grid(torch.full((1, 1, 64, 96), 2.0), torch.eye(4), cam, cam)
        >>> grid.shape, valid.shape, valid.all().item()
        (torch.Size([1, 64, 96, 2]), torch.Size([1, 1, 64, 96]), True)
        >>> torch.allclose(grid[0, 0, 0], torch.tensor([1 / 96 - 1, 1 / 64 - 1]), atol=1e-5)
        True
    """
    if not isinstance(depth, Tensor) or depth.ndim != 4 or depth.shape[1] != 1:
        shape = tuple(depth.shape) if isinstance(depth, Tensor) else type(depth).__name__
        raise ValueError(f"depth must have shape (B, 1, H, W), got {shape}")
    if kind not in ("z", "range"):
        raise ValueError(f"kind must be 'z' or 'range', got {kind!r}")
    batch, _, height, width = depth.shape
    if T_src_tgt.ndim == 2:
        T_src_tgt = T_src_tgt.expand(batch, 4, 4)
    if (
        T_src_tgt.shape[-2:] != (4, 4)
        or T_src_tgt.ndim != 3
        or T_src_tgt.shape[0] not in (1, batch)
    ):
        raise ValueError(f"T_src_tgt must have shape ({batch}, 4, 4), got {tuple(T_src_tgt.shape)}")
    for name, camera in (("target", target), ("source", source)):
        if camera.batch_shape and camera.batch_shape[0] not in (1, batch):
            raise ValueError(
                f"{name} camera batch {tuple(camera.batch_shape)} does not match depth batch {batch}"
            )
    size = as_size(source_size) or source.size or (width, height)
    dtype = torch.promote_types(depth.dtype, target.dtype)
    pixels = pixel_grid(height, width, dtype, depth.device)

    d = depth[:, 0].to(dtype)
    points, valid = target.unproject_depth(_batch_pixels(target, pixels), d, kind)  # (B, H, W, 3)
    valid = valid & (d > min_depth)
    T = T_src_tgt.to(dtype)
    R, t = T[:, None, None, :3, :3], T[:, None, None, :3, 3]
    moved = (R @ points[..., None])[..., 0] + t
    projected, valid_source = source.project(moved)
    inside = source.in_image(projected, size)
    valid = valid & valid_source & inside
    return to_grid(projected, valid, size), valid[:, None]


def synthesize(
    source_images: Tensor,
    depth: Tensor,
    T_src_tgt: Tensor,
    target: CameraModel,
    source: CameraModel,
    *,
    kind: str = "z",
    mode: str = "bilinear",
    padding_mode: str = "border",
    min_depth: float = 1e-3,
) -> tuple[Tensor, Tensor]:
    """Warp ``source_images`` ``(B, C, Hs, Ws)`` onto the target view.

    Takes the arguments of ``warp_grid`` (the source size is the images' own) and returns
    ``(images (B, C, H, W), valid (B, 1, H, W) bool)``; invalid pixels hold what
    ``grid_sample`` reads there (the border pixels by default: unlike zeros, a border never
    darkens the valid pixels within half a pixel of the edge) and must be masked out of a loss.

    Example:
        A batch of two target frames, each warped from its own source frame 10 cm to the
        left, with a photometric loss over the valid pixels only:

        >>> from unicam import EUCM
        >>> cam = EUCM(60.0, 60.0, 47.5, 31.5, alpha=0.6, beta=1.1, size=(96, 64))
        >>> T_src_tgt = torch.eye(4).repeat(2, 1, 1)
        >>> T_src_tgt[:, 0, 3] = 0.1
        >>> source, target = torch.rand(2, 3, 64, 96), torch.rand(2, 3, 64, 96)
        >>> warped, valid = synthesize(source, torch.full((2, 1, 64, 96), 5.0), T_src_tgt, cam, cam)
        >>> warped.shape, valid.shape
        (torch.Size([2, 3, 64, 96]), torch.Size([2, 1, 64, 96]))
        >>> loss = ((warped - target).abs() * valid).sum() / valid.sum().clamp(min=1)
    """
    if source_images.ndim != 4:
        raise ValueError(
            f"source_images must have shape (B, C, H, W), got {tuple(source_images.shape)}"
        )
    size = (source_images.shape[-1], source_images.shape[-2])
    grid, valid = warp_grid(
        depth, T_src_tgt, target, source, kind=kind, source_size=size, min_depth=min_depth
    )
    grid = grid.to(source_images.dtype)
    if grid.shape[0] != source_images.shape[0]:
        grid = grid.expand(source_images.shape[0], *grid.shape[1:])
    warped = F.grid_sample(
        source_images, grid, mode=mode, padding_mode=padding_mode, align_corners=False
    )
    return warped, valid
