"""Sequences: EuRoC ASL folders, plain folders of frames, and the built-in synthetic room."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

import unicam.io
from unicam import CameraModel
from unicam.synthetic import reference_camera, render_sequence

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass
class Sequence:
    name: str
    frames: Tensor  # (N, 3, H, W) float32 in [0, 1] at the training resolution
    size: tuple[int, int]  # the original (width, height)
    truth: CameraModel | None = None  # ground truth at `size` (the original resolution), if known
    # Where the pixels are square: the frames' own size (read from files), or for a synthetic
    # sequence the size of the camera it was rendered through before the resize to `size`.
    square_size: tuple[int, int] | None = None
    # The synthetic sequence's ground truth, for --oracle: (N, 1, H, W) range depth and
    # (N, 4, 4) T_world_cam.
    depth: Tensor | None = None
    poses: Tensor | None = None


def _read_image(path: str) -> Tensor:
    from PIL import Image

    with Image.open(path) as image:
        grey = image.convert("L")
        data = torch.frombuffer(bytearray(grey.tobytes()), dtype=torch.uint8)
        return data.reshape(grey.height, grey.width).float() / 255.0


def _resize(images: Tensor, size: tuple[int, int]) -> Tensor:
    width, height = size
    if images.shape[-2:] == (height, width):
        return images
    return F.interpolate(images, size=(height, width), mode="area")


def _frame_paths(path: str) -> list[str]:
    """The frames of a EuRoC ASL sequence (ordered by timestamp) or of a plain folder."""
    for candidate in (os.path.join(path, "mav0", "cam0"), path):
        table = os.path.join(candidate, "data.csv")
        if os.path.isfile(table):
            rows = []
            with open(table) as file:
                for row in csv.reader(file):
                    if row and not row[0].lstrip().startswith("#"):
                        rows.append((int(row[0]), os.path.join(candidate, "data", row[1].strip())))
            return [name for _, name in sorted(rows)]
    if os.path.isdir(path):
        names = sorted(n for n in os.listdir(path) if n.lower().endswith(IMAGE_EXTENSIONS))
        if names:
            return [os.path.join(path, n) for n in names]
    raise SystemExit(f"--data {path}: no mav0/cam0/data.csv and no image files found")


def load_sequence(path: str, size: tuple[int, int], max_frames: int | None) -> Sequence:
    paths = _frame_paths(path)[:max_frames]
    if len(paths) < 3:
        raise SystemExit(f"--data {path}: {len(paths)} frames; at least 3 are needed")
    frames, original = [], None
    for name in paths:
        image = _read_image(name)
        if original is None:
            original = (image.shape[1], image.shape[0])
        elif (image.shape[1], image.shape[0]) != original:
            raise SystemExit(f"{name}: size {tuple(image.shape)} differs from the first frame's")
        frames.append(_resize(image[None, None], size)[0])
    frames = torch.stack(frames).expand(-1, 3, -1, -1).contiguous()
    return Sequence(os.path.basename(os.path.normpath(path)), frames, original)


def synthetic_sequence(
    truth: CameraModel, size, frames: int, seed: int, rotation: float, translation: float
) -> Sequence:
    sequence = render_sequence(
        truth.to(torch.float32),
        frames=frames,
        seed=seed,
        size=size,
        rotation=rotation,
        translation=translation,
    )
    images = sequence.images.expand(-1, 3, -1, -1).contiguous()
    return Sequence(
        "synthetic",
        images,
        sequence.camera.size,
        truth.resize(size),
        depth=sequence.depth,
        poses=sequence.poses,
    )


def build_sequences(args) -> list[Sequence]:
    reference = unicam.io.load(args.reference) if args.reference else None
    if isinstance(reference, list):
        reference = reference[0]
    if not args.data:
        truth = reference if reference is not None else reference_camera(args.model, args.size)
        if truth.size is None:
            raise SystemExit("--reference: the calibration has no image size")
        sequence = synthetic_sequence(
            truth, args.size, args.frames, args.seed, args.rotation, args.translation
        )
        # Rendered at the training size through the resized truth; its pixels are square at
        # the truth's own size (EuRoC's 752 x 480 for the built-in reference cameras).
        native = reference if reference is not None else reference_camera(args.model)
        sequence.square_size = native.size
        return [sequence]
    sequences = [load_sequence(path, args.size, args.max_frames) for path in args.data]
    names = [s.name for s in sequences]
    if len(set(names)) != len(names):
        for index, sequence in enumerate(sequences):
            sequence.name = f"{index}_{sequence.name}"
    if reference is not None:
        for sequence in sequences:
            sequence.truth = reference.resize(sequence.size)
    return sequences
