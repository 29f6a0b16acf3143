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
    # (N, 1, H, W) grey, float32 in [0, 1] at the training resolution; the batches broadcast
    # it to the networks' 3 channels (a third of the memory of storing them).
    frames: Tensor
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
    return Sequence(os.path.basename(os.path.normpath(path)), torch.stack(frames), original)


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
    return Sequence(
        "synthetic",
        sequence.images,
        sequence.camera.size,
        truth.resize(size),
        depth=sequence.depth,
        poses=sequence.poses,
    )


def _references(args) -> list[CameraModel | None]:
    """One reference camera (or None) per sequence: ``--reference`` once for all, or once per
    ``--data``."""
    count = max(len(args.data), 1)
    if len(args.reference) not in (0, 1, count):
        raise SystemExit(
            f"--reference given {len(args.reference)} times; give it once (for every "
            f"sequence) or once per --data ({count})"
        )
    references = []
    for path in args.reference:
        camera = unicam.io.load(path)
        references.append(camera[0] if isinstance(camera, list) else camera)
    if len(references) <= 1:
        return (references or [None]) * count
    return references


def build_sequences(args) -> list[Sequence]:
    references = _references(args)
    if not args.data:
        reference = references[0]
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
    for sequence, reference in zip(sequences, references, strict=True):
        if reference is not None:
            sequence.truth = reference.resize(sequence.size)
    return sequences


class GlobalBatches:
    """The samples of every step, for every process: a distributed sampler whose order does not
    depend on the number of processes.

    ``samples`` are ``(sequence index, target frame)`` pairs. Each epoch's order is a
    permutation drawn from a generator seeded by (seed, epoch) alone; step ``i`` takes the
    global batch ``order[i B : (i + 1) B]`` (wrapping around), and the flips and colour jitter
    of that global batch are drawn from the same generator, ``B`` at a time, in that order. A
    process of rank ``r`` among ``W`` takes slots ``r B / W`` to ``(r + 1) B / W`` of each
    global batch, with their flips and jitter: disjoint shares whose union is exactly what one
    process with batch ``B`` would draw, so 2 processes of ``B / 2`` see the same data and
    augmentations as 1 of ``B``, and a run resumed on another number of processes continues
    with the same batches.

    ``weighting``: ``"frames"`` (every sample once an epoch, so sequences in proportion to
    their lengths) or ``"even"`` (every sequence equally often: each contributes as many samples
    an epoch as the longest, its own repeated in fresh permutations).
    """

    def __init__(
        self,
        samples: list[tuple[int, int]],
        batch_size: int,
        seed: int,
        flip: bool = True,
        weighting: str = "frames",
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        if batch_size % world_size:
            raise SystemExit(
                f"--batch-size {batch_size} (the global batch) must be a multiple of the "
                f"number of processes, {world_size}"
            )
        if weighting not in ("frames", "even"):
            raise ValueError(f"weighting must be 'frames' or 'even', got {weighting!r}")
        self.samples, self.batch_size, self.seed = samples, batch_size, seed
        self.flip, self.weighting = flip, weighting
        self.rank, self.world_size = rank, world_size
        self.per_rank = batch_size // world_size
        by_sequence: dict[int, list[int]] = {}
        for index, (sequence, _) in enumerate(samples):
            by_sequence.setdefault(sequence, []).append(index)
        self._by_sequence = list(by_sequence.values())
        self._longest = max(map(len, self._by_sequence))
        self.generator: torch.Generator | None = None
        self.order: Tensor | None = None

    def __len__(self) -> int:
        """Samples an epoch: all of them, or with ``"even"`` the longest sequence's times the
        number of sequences."""
        if self.weighting == "frames":
            return len(self.samples)
        return self._longest * len(self._by_sequence)

    def set_epoch(self, epoch: int) -> None:
        """Reseed for ``epoch``: every random choice of the epoch follows from (seed, epoch)."""
        self.generator = torch.Generator().manual_seed(self.seed * 100_003 + epoch)
        if self.weighting == "frames":
            self.order = torch.randperm(len(self.samples), generator=self.generator)
            return
        longest, pool = self._longest, []
        for indices in self._by_sequence:
            repeats = -(-longest // len(indices))
            drawn = torch.cat(
                [torch.randperm(len(indices), generator=self.generator) for _ in range(repeats)]
            )[:longest]
            pool.append(torch.tensor(indices)[drawn])
        pool = torch.cat(pool)
        self.order = pool[torch.randperm(len(pool), generator=self.generator)]

    def batch(self, index: int) -> tuple[list[tuple[int, int]], Tensor, Tensor]:
        """Step ``index``'s share of this process: its samples, flips ``(b,)`` bool and colour
        jitter ``(b, 2)`` in [0, 1) (brightness, contrast), ``b = B / W``. Steps must be taken
        in order within an epoch (the flips and jitter are drawn as they come)."""
        B, n = self.batch_size, len(self.order)
        chosen = [self.samples[int(self.order[(index * B + j) % n])] for j in range(B)]
        flip = torch.zeros(B, dtype=torch.bool)
        if self.flip:
            flip = torch.rand(B, generator=self.generator) < 0.5
        jitter = torch.rand(B, 2, generator=self.generator)
        share = slice(self.rank * self.per_rank, (self.rank + 1) * self.per_rank)
        return chosen[share], flip[share], jitter[share]
