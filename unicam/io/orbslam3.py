"""ORB-SLAM3 settings YAML (``Camera.type``): both layouts, stereo pairs as two cameras.

``Camera.type`` PinHole (fx, fy, cx, cy, k1, k2, p1, p2 and an optional k3: Pinhole where the
distortion is zero, RadTan where k3 is zero, the OpenCV model otherwise), KannalaBrandt8 (fx, fy,
cx, cy, k1..k4: KB4) and Rectified (fx, fy, cx, cy: Pinhole). ``File.version: "1.0"`` files name
the cameras ``Camera1.*`` and ``Camera2.*``; the old layout ``Camera.*`` and ``Camera2.*``. The
image size is ``Camera.width`` / ``Camera.height`` in both, shared by the pair. The old stereo
layout's ``LEFT.*`` / ``RIGHT.*`` rectification blocks and every other setting are metadata.
Pixel centres as OpenCV's (0, 0).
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

_OPTIONAL = {"k3": 0.0}  # ORB-SLAM3 reads Camera1.k3 when it is there


def _detect(document: dict) -> str | bool:
    for key in ("Camera.type", "File.version"):
        if key in document:
            return repr(key)
    return False


def _read_orbslam3(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    version = document.get("File.version")
    if version is not None and str(version) != "1.0":
        raise reader.error("File.version", f"expected '1.0' (or no File.version), got {version!r}")
    camera_type = reader.string(reader.require(document, "Camera.type", ""), "Camera.type")
    table = _table("orbslam3")
    forms = table.get((camera_type,))
    if forms is None:
        raise reader.error(
            "Camera.type",
            f"unknown Camera.type {camera_type!r}; unicam reads {', '.join(k[0] for k in table)}",
        )
    first = "Camera1" if version is not None else "Camera"
    prefixes = [first] + (["Camera2"] if "Camera2.fx" in document else [])
    size = reader.size_fields(document, ("Camera.width", "Camera.height"))
    names = forms[0].intrinsics + forms[0].distortion
    parsed, used = [], {"Camera.type", "Camera.width", "Camera.height"}
    for prefix in prefixes:
        values = {}
        for name in names:
            key = f"{prefix}.{name}"
            if key not in document and name in _OPTIONAL:
                values[name] = _OPTIONAL[name]
                continue
            values[name] = reader.number(
                reader.require(document, key, "", f" for Camera.type {camera_type!r}"), key
            )
            used.add(key)
        parsed.append(_decode(reader, forms, values, f"{prefix}.fx", size))
    file = {k: v for k, v in document.items() if k not in used}
    return parsed, Metadata("orbslam3", file, [])


def _write_orbslam3(cameras: list[CameraModel], metadata: Metadata) -> str:
    if len(cameras) > 2:
        raise ValueError(
            f"ORB-SLAM3 settings hold one camera or a stereo pair, got {len(cameras)} cameras"
        )
    by_model = _writer_forms("orbslam3")
    old = bool(metadata.file) and "File.version" not in metadata.file
    prefixes = ["Camera" if old else "Camera1", "Camera2"]
    entries, types, sizes = {}, set(), set()
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which ORB-SLAM3 "
                f"settings cannot hold; they hold {', '.join(by_model)}"
            )
        form, values = _encode(by_model[camera.name], _values(camera), f"camera {index}")
        types.add(form.key[0])
        sizes.add(tuple(_size(camera, index, "ORB-SLAM3 settings")))
        for name in form.intrinsics + form.distortion:
            if name in _OPTIONAL and values[name] == _OPTIONAL[name]:
                continue
            entries[f"{prefixes[index]}.{name}"] = values[name]
    if len(types) > 1 or len(sizes) > 1:
        raise ValueError(
            "ORB-SLAM3 stereo settings hold one Camera.type and one image size for both "
            f"cameras; got {sorted(types)} and {sorted(sizes)}"
        )
    clash = [key for key in metadata.file if key in entries or key in ("Camera.type",)]
    clash += [k for k in metadata.file if k in ("Camera.width", "Camera.height")]
    if clash:
        raise ValueError(
            f"metadata (file) sets {clash[0]!r}, which the cameras themselves write in ORB-SLAM3 "
            "settings; remove it from the metadata"
        )
    ((width, height),) = sizes
    document: dict[str, Any] = {}
    if not old:
        document["File.version"] = metadata.file.get("File.version", "1.0")
    document["Camera.type"] = types.pop()
    document.update(entries)
    document["Camera.width"], document["Camera.height"] = width, height
    document.update((k, v) for k, v in metadata.file.items() if k != "File.version")
    return _dump_opencv_yaml(document, "%YAML:1.0")


FORMAT = Format(
    name="orbslam3",
    title="ORB-SLAM3 settings YAML",
    hint="ORB-SLAM3 settings (Camera.type)",
    detect=_detect,
    read=_read_orbslam3,
    write=_write_orbslam3,
    explain=True,
)
