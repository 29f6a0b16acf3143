"""ROS ``camera_info`` YAML (camera_calibration_parsers, camera_info_manager).

``camera_matrix`` is K, row by row (no skew); ``distortion_model`` plumb_bob (k1, k2, p1, p2,
k3: Pinhole where all are zero, RadTan where k3 is, the OpenCV model otherwise),
rational_polynomial (k1, k2, p1, p2, k3, k4, k5, k6: the OpenCV model) or equidistant (k1..k4:
KB4). ``rectification_matrix``, ``projection_matrix`` and ``camera_name`` are metadata (written
back, or the identity and K's projection for a camera without them). Pixel centres as OpenCV's.
"""

from __future__ import annotations

from typing import Any

from ..base import CameraModel
from ._common import (
    Format,
    Metadata,
    _decode,
    _dump_opencv_yaml,
    _encode,
    _Parsed,
    _Reader,
    _size,
    _table,
    _values,
    _writer_forms,
)

_CAMERA_KEYS = (
    "image_width",
    "image_height",
    "camera_matrix",
    "distortion_model",
    "distortion_coefficients",
)


def _matrix(reader: _Reader, document: dict, key: str, rows: int, cols: int | None) -> list:
    entry = reader.mapping(reader.require(document, key, ""), key)
    data = reader.sequence(reader.require(entry, "data", key), f"{key}.data")
    for name, expected in (("rows", rows), ("cols", cols if cols is not None else len(data))):
        value = entry.get(name, expected)
        if value != expected:
            raise reader.error(f"{key}.{name}", f"expected {expected}, got {value!r}")
    if cols is not None and len(data) != rows * cols:
        raise reader.error(f"{key}.data", f"expected {rows * cols} numbers, got {len(data)}")
    return [reader.number(item, f"{key}.data[{index}]") for index, item in enumerate(data)]


def _read_ros(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    model = reader.string(reader.require(document, "distortion_model", ""), "distortion_model")
    table = _table("ros")
    forms = table.get((model,))
    if forms is None:
        raise reader.error(
            "distortion_model",
            f"unknown distortion_model {model!r}; unicam reads {', '.join(k[0] for k in table)}",
        )
    k = _matrix(reader, document, "camera_matrix", 3, 3)
    if k[1] != 0 or k[3] != 0 or k[6:] != [0, 0, 1]:
        raise reader.error(
            "camera_matrix.data",
            f"expected [fx, 0, cx, 0, fy, cy, 0, 0, 1] (no skew), got {k}",
        )
    coefficients = _matrix(reader, document, "distortion_coefficients", 1, None)
    names = forms[0].distortion
    if len(coefficients) != len(names):
        raise reader.error(
            "distortion_coefficients.data",
            f"expected {len(names)} numbers [{', '.join(names)}] for distortion_model "
            f"{model!r}, got {len(coefficients)}",
        )
    values = dict(zip(forms[0].intrinsics, (k[0], k[4], k[2], k[5]), strict=True))
    values.update(zip(names, coefficients, strict=True))
    size = reader.size_fields(document, ("image_width", "image_height"))
    camera = _decode(reader, forms, values, "distortion_model", size)
    file = {key: value for key, value in document.items() if key not in _CAMERA_KEYS}
    return [camera], Metadata("ros", file, [])


def _write_ros(cameras: list[CameraModel], metadata: Metadata) -> str:
    if len(cameras) != 1:
        raise ValueError(
            f"a ROS camera_info file holds one camera, got {len(cameras)}: save each to its own file"
        )
    (camera,) = cameras
    by_model = _writer_forms("ros")
    if camera.name not in by_model:
        raise ValueError(
            f"camera 0 is {type(camera).__name__} ({camera.name!r}), which a ROS camera_info "
            f"cannot hold; it holds {', '.join(by_model)}"
        )
    clash = [key for key in metadata.file if key in _CAMERA_KEYS]
    if clash:
        raise ValueError(
            f"metadata (file) sets {clash[0]!r}, which the camera itself writes in a ROS "
            "camera_info; remove it from the metadata"
        )
    form, values = _encode(by_model[camera.name], _values(camera), "camera 0")
    fx, fy, cx, cy = (values[n] for n in form.intrinsics)
    width, height = _size(camera, 0, "a ROS camera_info")
    coefficients = [values[n] for n in form.distortion]
    # camera_calibration_parsers' own order
    document: dict[str, Any] = {
        "image_width": width,
        "image_height": height,
        "camera_name": metadata.file.get("camera_name", "camera"),
        "camera_matrix": {"rows": 3, "cols": 3, "data": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]},
        "distortion_model": form.key[0],
        "distortion_coefficients": {"rows": 1, "cols": len(coefficients), "data": coefficients},
        "rectification_matrix": metadata.file.get(
            "rectification_matrix",
            {"rows": 3, "cols": 3, "data": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]},
        ),
        "projection_matrix": metadata.file.get(
            "projection_matrix",
            {
                "rows": 3,
                "cols": 4,
                "data": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            },
        ),
    }
    document.update((k, v) for k, v in metadata.file.items() if k not in document)
    return _dump_opencv_yaml(document, metadata.directive)


def _detect(document: dict) -> str | bool:
    if "camera_matrix" in document and "distortion_model" in document:
        return "'camera_matrix' and 'distortion_model'"
    return False


FORMAT = Format(
    name="ros",
    title="ROS camera_info YAML",
    hint="a ROS camera_info (camera_matrix, distortion_model)",
    detect=_detect,
    read=_read_ros,
    write=_write_ros,
    explain=True,
)
