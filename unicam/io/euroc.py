"""EuRoC's ``sensor.yaml`` (read only): pinhole + radial-tangential (RadTan) or equidistant (KB4)."""

from __future__ import annotations

from ._common import Format, Metadata, _Parsed, _read_form, _Reader, _table

_EUROC_CAMERA_KEYS = (
    "camera_model",
    "intrinsics",
    "distortion_model",
    "distortion_coefficients",
    "resolution",
)


def _read_euroc(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    table = _table("euroc")
    camera_models = sorted({c for c, _ in table})
    distortions = sorted({d for _, d in table})
    camera = _read_form(
        reader,
        document,
        "",
        table,
        "unicam reads EuRoC's",
        "distortion_coefficients",
        camera_models,
        distortions,
    )
    file = {k: v for k, v in document.items() if k not in _EUROC_CAMERA_KEYS}
    return [camera], Metadata("euroc", file, [])


def _detect_euroc(document: dict) -> str | bool:
    sensor = document.get("sensor_type")
    if "camera_model" in document and sensor in (None, "camera"):
        return "'camera_model'" + (" and sensor_type 'camera'" if sensor else "")
    return False


FORMAT = Format(
    name="euroc",
    title="EuRoC sensor.yaml",
    hint="a EuRoC sensor.yaml (camera_model, intrinsics, ...)",
    detect=_detect_euroc,
    read=_read_euroc,
    explain=True,
)
