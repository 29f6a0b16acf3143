"""Geometric self-calibration: a camera's intrinsics from a video, with no target.

Point tracks (``tracks``), multi-view geometry on rays (``geometry``), bundle adjustment with
the intrinsics among the unknowns (``bundle``) and the pipeline that ties them together with
its refusals and uncertainty report (``pipeline``: ``calibrate``); ``frames`` reads the video. OpenCV
(``pip install unicam[calib]``) is needed for tracking and reading images, and is imported
only when they run: ``import unicam.calib`` stays light.

Example:
    >>> from unicam.calib import CalibrationOptions, calibrate
    >>> CalibrationOptions().min_rotation
    3.0
"""

from .bundle import Reconstruction, adjust, intrinsics_covariance
from .frames import FrameSource, open_frames
from .pipeline import (
    Calibration,
    CalibrationOptions,
    CalibrationRefused,
    CalibrationReport,
    NoRotation,
    PoorlyConstrained,
    ReconstructionFailed,
    StaticFrames,
    TooFewFrames,
    TooLittleTexture,
    calibrate,
    calibrate_tracks,
    size_guess,
)
from .tracks import TrackerOptions, Tracks, track

__all__ = [
    "Calibration",
    "CalibrationOptions",
    "CalibrationRefused",
    "CalibrationReport",
    "FrameSource",
    "NoRotation",
    "PoorlyConstrained",
    "Reconstruction",
    "ReconstructionFailed",
    "StaticFrames",
    "TooFewFrames",
    "TooLittleTexture",
    "TrackerOptions",
    "Tracks",
    "adjust",
    "calibrate",
    "calibrate_tracks",
    "intrinsics_covariance",
    "open_frames",
    "size_guess",
    "track",
]
