"""Reading the frames to calibrate from: a EuRoC ASL folder, a folder of images, a video file.

``open_frames(path)`` tells the three apart and returns a ``FrameSource``: the frame count
where it is known, the names of the frames, and an iterator over grey uint8 images (read
lazily, one at a time, so a long video never sits in memory). Images and videos are read
with OpenCV (``pip install unicam[calib]``).
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

__all__ = ["FrameSource", "IMAGE_EXTENSIONS", "open_frames"]

#: File name endings read as images in a folder (``.png``, ``.jpg``, ...; case ignored).
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


def opencv(purpose: str = "reading frames"):
    """OpenCV's ``cv2``, imported on first use (``import unicam.calib`` stays light), or an
    ImportError saying that ``purpose`` needs it and which extra installs it.

    Example:
        >>> opencv("tracking").__name__
        'cv2'
    """
    try:
        import cv2
    except ImportError:
        raise ImportError(
            f"{purpose} needs OpenCV, which is not installed: pip install unicam[calib]"
        ) from None
    return cv2


def _natural_key(name: str) -> list:
    """Sort ``frame2.png`` before ``frame10.png``."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


@dataclass
class FrameSource:
    """Frames to read, lazily.

    Attributes:
        path: what was opened.
        kind: ``"euroc"``, ``"images"`` or ``"video"``.
        files: the image files in order (empty for a video).
        count: the number of frames (a video's as its container reports it, may be 0).
        step: every ``step``-th frame is read.
        limit: at most this many frames are read (None: all).

    Example:
        >>> import os, tempfile
        >>> import torch
        >>> from unicam.synthetic import write_png
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     for index in range(5):
        ...         write_png(os.path.join(folder, f"f{index}.png"), torch.full((4, 6), index / 8))
        ...     source = open_frames(folder, step=2)
        ...     print(source.kind, len(source), [int(image[0, 0]) for image in source])
        images 3 [0, 64, 128]
    """

    path: str
    kind: str
    files: list[str] = field(default_factory=list)
    count: int = 0
    step: int = 1
    limit: int | None = None

    def __iter__(self) -> Iterator[np.ndarray]:
        cv2 = opencv()
        taken = 0
        if self.kind == "video":
            capture = cv2.VideoCapture(self.path)
            if not capture.isOpened():
                raise ValueError(f"cannot read {self.path}: OpenCV cannot open it as a video")
            index = 0
            try:
                while self.limit is None or taken < self.limit:
                    ok, frame = capture.read()
                    if not ok:
                        break
                    if index % self.step == 0:
                        taken += 1
                        yield cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame
                    index += 1
            finally:
                capture.release()
            return
        for file in self.files[:: self.step]:
            if self.limit is not None and taken >= self.limit:
                break
            image = cv2.imread(file, cv2.IMREAD_GRAYSCALE)
            if image is None:
                raise ValueError(f"cannot read {file}: not an image OpenCV can read")
            taken += 1
            yield image

    def __len__(self) -> int:
        total = len(self.files) if self.kind != "video" else self.count
        total = -(-total // self.step)
        return total if self.limit is None else min(total, self.limit)


def _euroc_folder(path: str, camera: str) -> str | None:
    """The ``.../mav0/<camera>`` folder of a EuRoC ASL layout under ``path``, if any."""
    for candidate in (
        os.path.join(path, "mav0", camera),
        os.path.join(path, camera),
        path,
    ):
        if os.path.isfile(os.path.join(candidate, "data.csv")) and os.path.isdir(
            os.path.join(candidate, "data")
        ):
            return candidate
    return None


def _euroc_files(folder: str) -> list[str]:
    files = []
    with open(os.path.join(folder, "data.csv"), newline="") as handle:
        for row in csv.reader(handle):
            if not row or row[0].lstrip().startswith("#"):
                continue
            if len(row) < 2:
                raise ValueError(
                    f"{os.path.join(folder, 'data.csv')}: expected 'timestamp,filename' rows, got {row!r}"
                )
            files.append(os.path.join(folder, "data", row[1].strip()))
    missing = [f for f in files if not os.path.isfile(f)]
    if missing:
        raise ValueError(
            f"{folder}: data.csv lists {len(missing)} missing images, first {missing[0]}"
        )
    return files


def open_frames(
    path: str | os.PathLike,
    *,
    camera: str = "cam0",
    step: int = 1,
    limit: int | None = None,
) -> FrameSource:
    """Open a EuRoC ASL folder, a folder of images or a video file for reading frames.

    Args:
        path: a EuRoC dataset folder (``mav0/<camera>/data.csv`` below it; the ``mav0`` or
            camera folder itself works too), a folder of images (read in natural name order:
            ``2.png`` before ``10.png``) or a video file OpenCV can decode.
        camera: the EuRoC camera folder (``cam0``, ``cam1``).
        step: read every ``step``-th frame.
        limit: read at most this many frames.

    Returns:
        A ``FrameSource`` (iterate it for grey uint8 frames).

    Raises:
        ValueError: nothing readable at ``path`` (the message says what was looked for).

    Example:
        >>> import tempfile
        >>> from unicam.synthetic import reference_camera, render_sequence, write_euroc
        >>> sequence = render_sequence(reference_camera("ds", (48, 32)), frames=3, supersample=1)
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     source = open_frames(write_euroc(sequence, folder))
        ...     frames = list(source)
        >>> source.kind, len(frames), frames[0].shape, frames[0].dtype
        ('euroc', 3, (32, 48), dtype('uint8'))
    """
    path = os.fspath(path)
    if not isinstance(step, int) or step < 1:
        raise ValueError(f"step must be a positive integer, got {step!r}")
    if limit is not None and (not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit must be a positive integer, got {limit!r}")
    if not os.path.exists(path):
        raise ValueError(f"cannot read {path}: no such file or folder")
    if os.path.isdir(path):
        folder = _euroc_folder(path, camera)
        if folder is not None:
            return FrameSource(path, "euroc", _euroc_files(folder), step=step, limit=limit)
        names = sorted(
            (n for n in os.listdir(path) if n.lower().endswith(IMAGE_EXTENSIONS)), key=_natural_key
        )
        if not names:
            raise ValueError(
                f"cannot read {path}: no EuRoC layout (mav0/{camera}/data.csv) and no images "
                f"({', '.join(IMAGE_EXTENSIONS)}) in it"
            )
        files = [os.path.join(path, n) for n in names]
        return FrameSource(path, "images", files, step=step, limit=limit)
    cv2 = opencv()
    capture = cv2.VideoCapture(path)
    try:
        if not capture.isOpened():
            raise ValueError(f"cannot read {path}: not a video OpenCV can open")
        count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    finally:
        capture.release()
    return FrameSource(path, "video", [], count=count, step=step, limit=limit)
