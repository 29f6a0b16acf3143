"""kornia interop: unicam cameras to and from kornia's camera classes.

- ``kornia.geometry.camera.PinholeCamera`` (intrinsics and extrinsics as 4 x 4 matrices, a
  height and width per camera): ``to_kornia_pinhole`` and ``from_kornia``; Pinhole only.
- ``kornia.sensors.camera`` models: ``PinholeModel`` (Pinhole), ``BrownConradyModel``
  (``fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6``: RadTan where k3..k6 are zero, the OpenCV
  model otherwise) and ``KannalaBrandtK3`` (``fx, fy, cx, cy, k0..k3``: KB4): ``to_kornia`` and
  ``from_kornia``.

kornia, OpenCV and unicam agree on pixel centres (the top-left pixel's at (0, 0)), so the numbers
pass unchanged; batches of cameras pass as batches. kornia is imported when a function is
called (``pip install kornia``); unicam does not need it otherwise.
"""

from __future__ import annotations

from typing import Any

import torch

from . import models as _models
from .base import CameraModel

__all__ = ["from_kornia", "to_kornia", "to_kornia_pinhole"]

# unicam model -> (kornia.sensors.camera class name, the values kornia's params vector holds in
# its order by unicam's names, unicam parameters kornia has no place for and that must be zero)
_BROWN_CONRADY = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")
_SENSORS = {
    "pinhole": ("PinholeModel", ("fx", "fy", "cx", "cy"), ()),
    "radtan": ("BrownConradyModel", _BROWN_CONRADY, ()),
    "opencv": ("BrownConradyModel", _BROWN_CONRADY, ("s1", "s2", "s3", "s4")),
    "kb4": ("KannalaBrandtK3", ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"), ()),
}


def _kornia() -> Any:
    try:
        import kornia
        import kornia.geometry.camera
        import kornia.sensors.camera  # noqa: F401 (a submodule kornia does not import itself)
    except ImportError as error:
        raise ImportError("unicam.interop needs kornia: pip install kornia") from error
    return kornia


def _image_size(camera: CameraModel, size: Any) -> tuple[int, int]:
    size = tuple(size) if size is not None else camera.size
    if size is None:
        raise ValueError(
            "the camera has no image size, which kornia's cameras need: give size=(width, "
            "height) or build the camera with one"
        )
    return size


def to_kornia(camera: CameraModel, size: tuple[int, int] | None = None) -> Any:
    """The ``kornia.sensors.camera`` model of a Pinhole, RadTan or KB4 camera.

    Args:
        camera: a camera of batch shape ``*B``; its parameters become kornia's ``params``
            (``(*B, 4)``, ``(*B, 12)`` or ``(*B, 8)``), same dtype and device.
        size: the image size ``(width, height)``; default the camera's.

    Returns:
        ``PinholeModel``, ``BrownConradyModel`` (RadTan, with k3..k6 = 0) or
        ``KannalaBrandtK3`` (KB4).

    Raises:
        ValueError: a model kornia's sensors do not have (UCM, DS, ...), or no image size.
        ImportError: no kornia.

    Example:
        >>> import torch
        >>> from unicam import KB4
        >>> from kornia.geometry.vector import Vector3
        >>> cam = KB4(190.98, 190.97, 254.93, 256.90, 0.0035, 0.0007, -0.002, 0.0002, size=(512, 512))
        >>> model = to_kornia(cam)
        >>> type(model).__name__, model.params.shape
        ('KannalaBrandtK3', torch.Size([8]))
        >>> point = torch.tensor([0.3, -0.2, 1.0])
        >>> torch.allclose(model.project(Vector3(point)).data, cam.project(point)[0])
        True
    """
    if not isinstance(camera, CameraModel):
        raise TypeError(f"expected a unicam camera, got {type(camera).__name__}")
    if camera.name not in _SENSORS:
        raise ValueError(
            f"{type(camera).__name__} ({camera.name!r}) has no kornia.sensors.camera model; "
            f"kornia's are the models {', '.join(_SENSORS)}"
        )
    kind, names, zeros = _SENSORS[camera.name]
    params = dict(zip(camera.param_names, camera.params.unbind(-1), strict=True))
    for name in zeros:
        if bool((params[name] != 0).any()):
            raise ValueError(
                f"{type(camera).__name__} with {name} != 0 has no kornia.sensors.camera model "
                f"(kornia's {kind} has no {name})"
            )
    zero = torch.zeros_like(camera.params[..., 0])
    vector = torch.stack([params.get(name, zero) for name in names], dim=-1)
    width, height = _image_size(camera, size)
    kornia = _kornia()
    from kornia.image import ImageSize

    return getattr(kornia.sensors.camera, kind)(ImageSize(height, width), vector)


def to_kornia_pinhole(
    camera: CameraModel, extrinsics: torch.Tensor | None = None, size: tuple[int, int] | None = None
) -> Any:
    """``kornia.geometry.camera.PinholeCamera`` of a Pinhole camera (or a batch of them).

    Args:
        camera: a Pinhole of batch shape ``()`` or ``(B,)``.
        extrinsics: ``(B, 4, 4)`` world-to-camera transforms; default the identity.
        size: the image size ``(width, height)``; default the camera's.

    Returns:
        a ``PinholeCamera`` of B cameras (B = 1 for a single camera).

    Example:
        >>> from unicam import Pinhole
        >>> cam = Pinhole(458.654, 457.296, 367.215, 248.375, size=(752, 480))
        >>> kc = to_kornia_pinhole(cam)
        >>> kc.intrinsics[0, :3, :3]
        tensor([[458.6540,   0.0000, 367.2150],
                [  0.0000, 457.2960, 248.3750],
                [  0.0000,   0.0000,   1.0000]])
        >>> from_kornia(kc)
        Pinhole(fx=458.654, fy=457.296, cx=367.215, cy=248.375, size=(752, 480))
    """
    if not isinstance(camera, CameraModel) or camera.name != "pinhole":
        raise ValueError(
            f"kornia's PinholeCamera holds a Pinhole, got {type(camera).__name__}; convert it "
            "first (unicam.convert) or use to_kornia for kornia.sensors.camera's models"
        )
    params = camera.params.reshape(-1, 4)
    batch = params.shape[0]
    if len(camera.batch_shape) > 1:
        raise ValueError(f"expected a camera of batch shape () or (B,), got {camera.batch_shape}")
    width, height = _image_size(camera, size)
    k = torch.eye(4, dtype=params.dtype, device=params.device).repeat(batch, 1, 1)
    k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2] = params.unbind(-1)
    if extrinsics is None:
        extrinsics = torch.eye(4, dtype=params.dtype, device=params.device).repeat(batch, 1, 1)
    elif extrinsics.shape != (batch, 4, 4):
        raise ValueError(
            f"extrinsics must have shape ({batch}, 4, 4), got {tuple(extrinsics.shape)}"
        )
    full = torch.full((batch,), 1, dtype=params.dtype, device=params.device)
    kornia = _kornia()
    return kornia.geometry.camera.PinholeCamera(k, extrinsics, full * height, full * width)


def from_kornia(camera: Any) -> CameraModel:
    """A unicam camera from a kornia ``PinholeCamera`` or ``kornia.sensors.camera`` model.

    A ``PinholeCamera`` of B cameras gives a Pinhole of batch shape ``(B,)`` (``()`` for one);
    its extrinsics are not part of a unicam camera and are dropped. The image size is taken
    when all cameras share it. A ``BrownConradyModel`` with k3..k6 zero is a RadTan, with any
    of them nonzero the OpenCV model (when registered).

    Raises:
        ValueError: skew in K, a kornia model unicam lacks (``Orthographic``), or sizes that
            differ across the batch.

    Example:
        >>> import torch
        >>> from kornia.image import ImageSize
        >>> from kornia.sensors.camera import BrownConradyModel
        >>> params = torch.tensor([458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907,
        ...                        0.00019359, 1.76187114e-05, 0, 0, 0, 0], dtype=torch.float64)
        >>> from_kornia(BrownConradyModel(ImageSize(480, 752), params))
        RadTan(fx=458.654, fy=457.296, cx=367.215, cy=248.375, k1=-0.283408, k2=0.0739591, p1=0.00019359, p2=1.76187e-05, size=(752, 480), dtype=torch.float64)
    """
    kornia = _kornia()
    if isinstance(camera, kornia.geometry.camera.PinholeCamera):
        k = camera.intrinsics
        if bool((k[:, 0, 1] != 0).any()):
            raise ValueError(
                "the PinholeCamera's intrinsics have skew (K[0, 1] != 0), which unicam's Pinhole has not"
            )
        params = torch.stack([k[:, 0, 0], k[:, 1, 1], k[:, 0, 2], k[:, 1, 2]], dim=-1)
        sizes = {
            (int(w), int(h))
            for w, h in zip(camera.width.tolist(), camera.height.tolist(), strict=True)
        }
        size = sizes.pop() if len(sizes) == 1 else None
        if len(params) == 1:
            params = params[0]
        return _models.get_model("pinhole").from_params(params, size)
    sensors = kornia.sensors.camera
    found = [
        name
        for name, (kind, _, _) in _SENSORS.items()
        if name != "opencv" and type(camera) is getattr(sensors, kind)
    ]
    if not found:
        raise ValueError(
            f"kornia's {type(camera).__name__} has no unicam model; unicam reads "
            + ", ".join(sorted({kind for kind, _, _ in _SENSORS.values()}))
        )
    name = found[0]
    names = _SENSORS[name][1]
    values = dict(zip(names, camera.params.unbind(-1), strict=True))
    if name == "radtan" and any(bool((values[n] != 0).any()) for n in ("k3", "k4", "k5", "k6")):
        name = "opencv"
    model = _models.get_model(name)
    zero = torch.zeros_like(camera.params[..., 0])
    params = torch.stack([values.get(n, zero) for n in model.param_names], dim=-1)
    size = camera.image_size
    return model.from_params(params, (int(size.width), int(size.height)))
