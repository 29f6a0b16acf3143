"""Basalt's calibration JSON (``value0``): camera_type pinhole, ucm, eucm, ds, kb4."""

from __future__ import annotations

from typing import Any

from ..base import CameraModel
from ._common import (
    Format,
    Metadata,
    _choose,
    _dump_json,
    _encode,
    _no_clash,
    _Parsed,
    _Reader,
    _size,
    _table,
    _values,
    _writer_forms,
)

# Basalt's camera types that have no unicam model.
_BASALT_UNMODELLED = ("bal", "pinhole-radtan8")


def _read_basalt(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    others = [key for key in document if key != "value0"]
    if others:
        raise reader.error(
            "", f"unexpected top-level {others[0]!r}; a Basalt calibration holds only 'value0'"
        )
    value0 = reader.mapping(document["value0"], "value0")
    intrinsics = reader.sequence(
        reader.require(value0, "intrinsics", "value0"), "value0.intrinsics"
    )
    resolution = reader.sequence(
        reader.require(value0, "resolution", "value0"), "value0.resolution"
    )
    if not intrinsics:
        raise reader.error("value0.intrinsics", "expected at least one camera, got an empty list")
    if len(resolution) != len(intrinsics):
        raise reader.error(
            "value0.resolution",
            f"expected one [width, height] per camera ({len(intrinsics)} in value0.intrinsics), "
            f"got {len(resolution)}",
        )
    basalt = _table("basalt")
    parsed, extras = [], []
    for index, entry in enumerate(intrinsics):
        where = f"value0.intrinsics[{index}]"
        entry = reader.mapping(entry, where)
        camera_type = reader.string(
            reader.require(entry, "camera_type", where), f"{where}.camera_type"
        )
        forms = basalt.get((camera_type,))
        if forms is None:
            known = (
                "Basalt's, but not modelled by unicam"
                if camera_type in _BASALT_UNMODELLED
                else "unknown"
            )
            names = ", ".join(key[0] for key, found in basalt.items() if found[0].model)
            raise reader.error(
                f"{where}.camera_type",
                f"camera_type {camera_type!r} is {known}; unicam reads {names}",
            )
        model = _choose(forms, {}).model
        context = f"camera_type {camera_type!r}"
        values = reader.named(
            reader.require(entry, "intrinsics", where),
            f"{where}.intrinsics",
            model.param_names,
            context,
        )
        size = reader.size(resolution[index], f"value0.resolution[{index}]")
        parsed.append(_Parsed(model, values, size, f"{where}.intrinsics"))
        extras.append({k: v for k, v in entry.items() if k not in ("camera_type", "intrinsics")})
    file = {k: v for k, v in value0.items() if k not in ("intrinsics", "resolution")}
    return parsed, Metadata("basalt", file, extras)


def _write_basalt(cameras: list[CameraModel], metadata: Metadata) -> str:
    by_model = _writer_forms("basalt")
    intrinsics, resolution = [], []
    _no_clash(
        metadata.file, lambda key: key in ("intrinsics", "resolution"), "file", "a Basalt file"
    )
    for index, camera in enumerate(cameras):
        if camera.name not in by_model:
            raise ValueError(
                f"camera {index} is {type(camera).__name__} ({camera.name!r}), which Basalt has "
                f"no camera_type for; Basalt files hold {', '.join(by_model)}"
            )
        form, values = _encode(by_model[camera.name], _values(camera), f"camera {index}")
        entry = {"camera_type": form.key[0], "intrinsics": values}
        if metadata.cameras:
            _no_clash(
                metadata.cameras[index],
                lambda key: key in ("camera_type", "intrinsics"),
                f"camera {index}",
                "a Basalt file",
            )
            entry.update(metadata.cameras[index])
        intrinsics.append(entry)
        resolution.append(_size(camera, index, "a Basalt file"))
    for key in ("T_imu_cam", "vignette"):  # Basalt's per-camera lists
        value = metadata.file.get(key)
        if isinstance(value, list) and len(value) != len(cameras):
            raise ValueError(
                f"metadata {key!r} holds {len(value)} entries (one per camera); saving {len(cameras)}"
            )
    # Basalt's own order: T_imu_cam, intrinsics, resolution, then the rest.
    value0: dict[str, Any] = {}
    if "T_imu_cam" in metadata.file:
        value0["T_imu_cam"] = metadata.file["T_imu_cam"]
    value0["intrinsics"] = intrinsics
    value0["resolution"] = resolution
    value0.update((k, v) for k, v in metadata.file.items() if k != "T_imu_cam")
    return _dump_json({"value0": value0}, indent=4)


FORMAT = Format(
    name="basalt",
    title="Basalt calibration JSON",
    hint="Basalt JSON (value0)",
    detect=lambda document: "value0" in document and "'value0'",
    read=_read_basalt,
    write=_write_basalt,
)
