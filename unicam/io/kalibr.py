"""Kalibr camchain YAML (``cam0``, ``cam1``, ...): pinhole + none / radtan / equidistant (Pinhole,
RadTan, KB4), omni + none (UCM), ds + none (DS), eucm + none (EUCM)."""

from __future__ import annotations

import re
from typing import Any

from ..base import CameraModel
from ._common import (
    Format,
    Metadata,
    _dump_opencv_yaml,
    _encode,
    _no_clash,
    _Parsed,
    _read_form,
    _Reader,
    _size,
    _table,
    _values,
    _writer_forms,
)

_KALIBR_CAMERA_MODELS = ("pinhole", "omni", "ds", "eucm")
_KALIBR_DISTORTIONS = ("none", "radtan", "equidistant", "fov")
_KALIBR_CAMERA_KEYS = ("camera_model", "intrinsics", "distortion_model", "distortion_coeffs")
_KALIBR_CAMERA_KEYS += ("resolution",)

_CAM_KEY = re.compile(r"cam(0|[1-9][0-9]*)")


def _kalibr_table() -> dict:
    """Kalibr's table in the order of Kalibr's own vocabulary (for messages)."""
    table = _table("kalibr")
    known = _KALIBR_CAMERA_MODELS, _KALIBR_DISTORTIONS

    def order(key: tuple[str, ...]) -> tuple[int, ...]:
        return tuple(v.index(k) if k in v else len(v) for v, k in zip(known, key, strict=True))

    return {key: table[key] for key in sorted(table, key=order)}


def _read_kalibr(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    indices = sorted(int(_CAM_KEY.fullmatch(key)[1]) for key in document if _is_cam_key(key))
    for expected, index in enumerate(indices):
        if index != expected:
            raise reader.error(
                f"cam{index}",
                f"cameras must be numbered cam0, cam1, ... without gaps: cam{expected} is missing",
            )
    parsed, extras = [], []
    for index in indices:
        prefix = f"cam{index}"
        entry = reader.mapping(document[prefix], prefix)
        parsed.append(
            _read_form(
                reader,
                entry,
                prefix,
                _kalibr_table(),
                "Kalibr's are",
                "distortion_coeffs",
                _KALIBR_CAMERA_MODELS,
                _KALIBR_DISTORTIONS,
            )
        )
        extras.append({k: v for k, v in entry.items() if k not in _KALIBR_CAMERA_KEYS})
    file = {k: v for k, v in document.items() if not _is_cam_key(k)}
    return parsed, Metadata("kalibr", file, extras)


def _is_cam_key(key: Any) -> bool:
    return isinstance(key, str) and _CAM_KEY.fullmatch(key) is not None


def _write_kalibr(cameras: list[CameraModel], metadata: Metadata) -> str:
    by_model = _writer_forms("kalibr")
    _no_clash(metadata.file, _is_cam_key, "file", "a Kalibr camchain")
    document: dict[str, Any] = {}
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which a Kalibr "
                "camchain cannot hold; Kalibr holds "
                + ", ".join(
                    dict.fromkeys(f.name for fs in _kalibr_table().values() for f in fs if f.model)
                )
            )
        form, values = _encode(by_model[camera.name], _values(camera), f"camera {index}")
        key = form.key
        entry = {
            "camera_model": key[0],
            "intrinsics": [values[name] for name in form.intrinsics],
            "distortion_model": key[1],
            "distortion_coeffs": [values[name] for name in form.distortion],
            "resolution": _size(camera, index, "a Kalibr camchain"),
        }
        if metadata.cameras:
            _no_clash(
                metadata.cameras[index],
                lambda key: key in _KALIBR_CAMERA_KEYS,
                f"camera {index}",
                "a Kalibr camchain",
            )
            entry.update(metadata.cameras[index])
        # Kalibr writes its camchain with PyYAML's sorted keys; keep that layout.
        document[f"cam{index}"] = {k: entry[k] for k in sorted(entry, key=str)}
    document.update(metadata.file)
    return _dump_opencv_yaml(document, metadata.directive)


FORMAT = Format(
    name="kalibr",
    title="Kalibr camchain YAML",
    hint="a Kalibr camchain (cam0, cam1, ...)",
    detect=lambda document: any(_is_cam_key(key) for key in document) and "'cam0'",
    read=_read_kalibr,
    write=_write_kalibr,
)
