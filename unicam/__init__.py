"""unicam: batched, differentiable camera models for PyTorch.

Example:
    >>> import torch
    >>> from unicam import EUCM
    >>> cam = EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.59, beta=1.13, size=(752, 480))
    >>> rays, valid = cam.unproject(torch.tensor([[100.0, 200.0]]))
    >>> pixels, _ = cam.project(rays)
    >>> torch.allclose(pixels, torch.tensor([[100.0, 200.0]]), atol=1e-3)
    True
"""

# The submodules, so that `import unicam` is enough for unicam.io.load, unicam.rectify, ...
from . import (
    convert,
    distortion,
    fastpath,
    functional,
    geometry,
    imageplane,
    interop,
    io,
    learn,
    numerics,
    rectify,
    solver,
    synthetic,
    warp,
)
from .base import Bound, CameraModel, FileForm, SpecialCase
from .models import (
    DS,
    EUCM,
    FOV,
    KB4,
    MODELS,
    UCM,
    Cylindrical,
    Equirectangular,
    Mei,
    OpenCV,
    Pinhole,
    RadTan,
    RadTanThinPrismFisheye,
    ThinPrismFisheye,
    get_model,
)

__version__ = "0.1.0"

__all__ = [
    "DS",
    "EUCM",
    "FOV",
    "Cylindrical",
    "Equirectangular",
    "KB4",
    "MODELS",
    "Mei",
    "OpenCV",
    "UCM",
    "Bound",
    "CameraModel",
    "FileForm",
    "Pinhole",
    "RadTan",
    "RadTanThinPrismFisheye",
    "SpecialCase",
    "ThinPrismFisheye",
    "get_model",
    "convert",
    "distortion",
    "fastpath",
    "functional",
    "geometry",
    "imageplane",
    "interop",
    "io",
    "learn",
    "numerics",
    "rectify",
    "solver",
    "synthetic",
    "warp",
]
