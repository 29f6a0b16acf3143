"""One file per camera model; the registry maps each model's name to its class.

Example:
    >>> from unicam import MODELS
    >>> sorted(MODELS)
    ['ds', 'eucm', 'kb4', 'pinhole', 'radtan', 'ucm']
    >>> MODELS["eucm"].param_names
    ('fx', 'fy', 'cx', 'cy', 'alpha', 'beta')
"""

from .ds import DS
from .eucm import EUCM
from .kb4 import KB4
from .pinhole import Pinhole
from .radtan import RadTan
from .ucm import UCM

# A new model is one new file and one entry here.
MODELS = {model.name: model for model in (Pinhole, UCM, EUCM, DS, KB4, RadTan)}
"""The registry: each model's ``name`` (``"pinhole"``, ``"ucm"``, ...) to its class, as
calibration files and ``unicam.get_model`` name them."""

__all__ = ["DS", "EUCM", "KB4", "MODELS", "UCM", "Pinhole", "RadTan"]
