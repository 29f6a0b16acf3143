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
from . import convert, io, learn, rectify, synthetic, warp
from .base import Bound, CameraModel
from .models import DS, EUCM, KB4, MODELS, UCM, Pinhole, RadTan
from .models.cylindrical import Cylindrical
from .models.equirectangular import Equirectangular

__version__ = "0.1.0"


def get_model(name: str) -> type[CameraModel]:
    """The camera model class registered under ``name`` (``"pinhole"``, ``"ucm"``, ...).

    Example:
        >>> get_model("ds").param_names
        ('fx', 'fy', 'cx', 'cy', 'xi', 'alpha')
    """
    try:
        return MODELS[name.lower()]
    except (KeyError, AttributeError):
        raise ValueError(
            f"unknown camera model {name!r}; expected one of {sorted(MODELS)}"
        ) from None


__all__ = [
    "DS",
    "EUCM",
    "Cylindrical",
    "Equirectangular",
    "KB4",
    "MODELS",
    "UCM",
    "Bound",
    "CameraModel",
    "Pinhole",
    "RadTan",
    "get_model",
    "convert",
    "io",
    "learn",
    "rectify",
    "synthetic",
    "warp",
]
