"""One file per camera model; the registry maps each model's name to its class.

The registry is the single source of truth: ``unicam.get_model``, the calibration files
(``unicam.io``), the conversions (``unicam.convert``) and the command line all read it.

What a new model needs (tests/test_registry.py checks every point for every model):

1. ``unicam/models/<name>.py``: a ``CameraModel`` subclass with ``name``, ``param_names``
   (``fx, fy, cx, cy`` first), ``bounds`` for the parameters that have them, and
   ``_project`` / ``_unproject`` on normalised coordinates, with a docstring and example.
2. Optionally in that class: ``files`` (its ``FileForm`` in Basalt, Kalibr, EuRoC files),
   ``special_cases`` (the models it contains exactly, a ``SpecialCase`` each),
   ``odd_under_flip`` and ``far_rays_converge``.
3. One entry in ``_REGISTERED`` below.
4. Tests: a ``Spec`` in tests/models_spec.py (the generic tests then cover it; panoramic
   models go in tests/test_panoramic.py instead), a reference implementation in
   benchmarks/naive.py, an example calibration in tests/test_io.py, and the file in
   mutation/catalogue.py's ``TESTS``.
5. Docs: a page in docs/models/ and a line in docs/api.md.

Example:
    >>> from unicam import MODELS
    >>> sorted(MODELS)
    ['cylindrical', 'ds', 'equirectangular', 'eucm', 'fov', 'kb4', 'mei', 'opencv', 'pinhole', 'rad_tan_thin_prism_fisheye', 'radtan', 'thin_prism_fisheye', 'ucm']
    >>> MODELS["eucm"].param_names
    ('fx', 'fy', 'cx', 'cy', 'alpha', 'beta')
"""

from __future__ import annotations

from ..base import CameraModel
from .cylindrical import Cylindrical
from .ds import DS
from .equirectangular import Equirectangular
from .eucm import EUCM
from .fov import FOV
from .kb4 import KB4
from .mei import Mei
from .opencv import OpenCV
from .pinhole import Pinhole
from .rad_tan_thin_prism_fisheye import RadTanThinPrismFisheye
from .radtan import RadTan
from .thin_prism_fisheye import ThinPrismFisheye
from .ucm import UCM

_REGISTERED = (
    Pinhole,
    UCM,
    EUCM,
    DS,
    KB4,
    RadTan,
    Mei,
    OpenCV,
    FOV,
    ThinPrismFisheye,
    RadTanThinPrismFisheye,
    Equirectangular,
    Cylindrical,
)

MODELS: dict[str, type[CameraModel]] = {model.name: model for model in _REGISTERED}
"""The registry: each model's ``name`` (``"pinhole"``, ``"ucm"``, ...) to its class, as
calibration files and ``unicam.get_model`` name them."""


def get_model(name: str | type[CameraModel]) -> type[CameraModel]:
    """The camera model class registered under ``name`` (``"pinhole"``, ``"ucm"``, ...); a
    model class is returned as it is. The one model lookup of the library.

    Raises:
        ValueError: an unknown name, naming the known ones.
        TypeError: neither a name nor a model class.

    Example:
        >>> get_model("ds").param_names
        ('fx', 'fy', 'cx', 'cy', 'xi', 'alpha')
        >>> get_model(UCM) is UCM
        True
    """
    if isinstance(name, type) and issubclass(name, CameraModel):
        return name
    if not isinstance(name, str):
        raise TypeError(f"expected a camera model class or name, got {name!r}")
    model = MODELS.get(name.lower())
    if model is None:
        raise ValueError(f"unknown camera model {name!r}; expected one of {sorted(MODELS)}")
    return model


__all__ = [
    "DS",
    "EUCM",
    "FOV",
    "KB4",
    "MODELS",
    "UCM",
    "Cylindrical",
    "Equirectangular",
    "Mei",
    "OpenCV",
    "Pinhole",
    "RadTan",
    "RadTanThinPrismFisheye",
    "ThinPrismFisheye",
    "get_model",
]
