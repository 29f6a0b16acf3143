"""A picture of a calibration: the tracks on a keyframe and the residuals over the image.

``draw(calibration)`` returns a BGR image (uint8) with two panels side by side: on the left,
the middle keyframe with the paths of the tracks it sees (green, from their first keyframe to
it); on the right, every observation's final reprojection error drawn as an arrow from where
it was tracked, magnified so that the median error is a few pixels long, coloured from blue
(small) to red (three times the median and above); outliers and observations left out are
grey dots. Drawn with OpenCV (``pip install unicam[calib]``).
"""

from __future__ import annotations

import numpy as np

from .frames import opencv
from .pipeline import Calibration

__all__ = ["draw", "save"]


def draw(calibration: Calibration, scale: float | None = None) -> np.ndarray:
    """The two-panel picture ``(H', 2 W', 3)`` uint8 BGR of a calibration.

    Args:
        calibration: what ``calibrate`` returned.
        scale: magnify the image by this factor before drawing (None: to about 800 pixels
            wide a panel), so that small images stay legible.

    Example:
        ``unicam.calib.calibrate``'s example draws its result (a calibration takes seconds):
        ``figure.draw(result)`` is ``(H', 2 W' + 6, 3)``.
    """
    cv2 = opencv("drawing")
    tracks = calibration.tracks
    width, height = tracks.size
    scale = scale or max(1.0, 800 / width)
    size = (round(width * scale), round(height * scale))
    base = (
        tracks.snapshot if tracks.snapshot is not None else np.full((height, width), 128, np.uint8)
    )
    base = cv2.resize(base, size, interpolation=cv2.INTER_LINEAR)
    left = cv2.cvtColor((base * 0.8).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    right = cv2.cvtColor((base * 0.35).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 pixel
    to_int = lambda p: np.round((p + 0.5) * scale * (1 << shift) - 0.5).astype(np.int32)  # noqa: E731

    # left: the paths of the tracks seen in the snapshot's keyframe
    here = tracks.snapshot_keyframe
    seen = np.unique(tracks.track[tracks.keyframe == here])
    for t in seen:
        mask = (tracks.track == t) & (tracks.keyframe <= here)
        path = to_int(tracks.pixel[mask])
        if path.shape[0] >= 2:
            cv2.polylines(left, [path[:, None]], False, (60, 200, 60), 1, cv2.LINE_AA, shift)
        cv2.circle(
            left, tuple(int(c) for c in path[-1]), 2 << shift, (80, 255, 80), -1, cv2.LINE_AA, shift
        )

    # right: the residuals of every observation, magnified
    used = calibration.used
    residual = calibration.residuals
    norm = np.linalg.norm(residual[used], axis=1)
    median = float(np.median(norm)) if norm.size else 1.0
    magnify = 4.0 / max(median, 1e-6) * (1 / scale)
    for p in tracks.pixel[~used]:
        cv2.circle(
            right,
            tuple(int(c) for c in to_int(p)),
            1 << shift,
            (110, 110, 110),
            -1,
            cv2.LINE_AA,
            shift,
        )
    order = np.argsort(norm)
    points, errors = tracks.pixel[used][order], residual[used][order]
    for p, e, n in zip(points, errors, norm[order], strict=True):
        level = min(n / (3 * max(median, 1e-9)), 1.0)
        colour = (int(255 * (1 - level)), int(120 * (1 - abs(2 * level - 1))), int(255 * level))
        start = tuple(int(c) for c in to_int(p))
        end = tuple(int(c) for c in to_int(p + e * magnify))
        cv2.line(right, start, end, colour, 1, cv2.LINE_AA, shift)
    report = calibration.report
    font = cv2.FONT_HERSHEY_SIMPLEX
    lines_left = [
        f"keyframe {here} of {report.keyframes_tracked}: {seen.size} tracks",
        f"{report.tracks} tracks, {report.frames} frames",
    ]
    lines_right = [
        f"residuals x{magnify * scale:.0f}: median {median:.3f} px, rms {report.reprojection_rms:.3f} px",
        f"{report.model}: predicted mapping error {report.predicted_mapping_error:.3f} px (1 sigma)",
    ]
    for panel, lines in ((left, lines_left), (right, lines_right)):
        for row, text in enumerate(lines):
            y = 22 + 22 * row
            cv2.putText(panel, text, (10, y), font, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(panel, text, (10, y), font, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    gap = np.full((size[1], 6, 3), 255, np.uint8)
    return np.concatenate((left, gap, right), axis=1)


def save(calibration: Calibration, path: str, scale: float | None = None) -> None:
    """Write ``draw(calibration)`` to ``path`` (any image format OpenCV writes, e.g. .png).

    Example:
        ``unicam calibrate`` writes ``OUT/tracks.png`` with it (the tutorial shows one);
        ``tests/test_calibrate.py`` reads it back. Raises ``OSError`` when it cannot write.
    """
    cv2 = opencv("drawing")
    if not cv2.imwrite(str(path), draw(calibration, scale)):
        raise OSError(f"cannot write {path}")
