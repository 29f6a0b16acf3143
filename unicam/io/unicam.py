"""unicam's own JSON: ``{"format": "unicam", "version": 1, "cameras": [...]}``; every registered
model."""

from __future__ import annotations

from typing import Any

from .. import models as _models
from ..base import CameraModel
from ._common import Format, Metadata, _dump_json, _kind, _Parsed, _Reader, _values

_UNICAM_VERSION = 1


def _read_unicam(reader: _Reader, document: dict) -> tuple[list[_Parsed], Metadata]:
    for key in document:
        if key not in ("format", "version", "cameras", "metadata"):
            raise reader.error(
                "", f"unexpected top-level {key!r}; expected format, version, cameras, metadata"
            )
    version = reader.require(document, "version", "")
    if isinstance(version, bool) or not isinstance(version, int):
        raise reader.error("version", f"expected an integer, got {_kind(version)}")
    if version != _UNICAM_VERSION:
        raise reader.error(
            "version", f"this unicam reads version {_UNICAM_VERSION} files, got version {version}"
        )
    cameras = reader.sequence(reader.require(document, "cameras", ""), "cameras")
    if not cameras:
        raise reader.error("cameras", "expected at least one camera, got an empty list")
    parsed, extras = [], []
    for index, entry in enumerate(cameras):
        where = f"cameras[{index}]"
        entry = reader.mapping(entry, where)
        for key in entry:
            if key not in ("model", "params", "size", "metadata"):
                raise reader.error(
                    where, f"unexpected {key!r}; expected model, params, size, metadata"
                )
        name = reader.string(reader.require(entry, "model", where), f"{where}.model")
        try:
            model = _models.get_model(name)
        except ValueError:
            known = ", ".join(sorted(_models.MODELS))
            raise reader.error(
                f"{where}.model", f"unknown model {name!r}; expected one of {known}"
            ) from None
        values = reader.named(
            reader.require(entry, "params", where),
            f"{where}.params",
            model.param_names,
            f"model {name!r}",
        )
        size = entry.get("size")
        size = None if size is None else reader.size(size, f"{where}.size")
        parsed.append(_Parsed(model, values, size, f"{where}.params"))
        extras.append(reader.mapping(entry.get("metadata", {}), f"{where}.metadata"))
    file = reader.mapping(document.get("metadata", {}), "metadata")
    return parsed, Metadata("unicam", file, extras)


def _write_unicam(cameras: list[CameraModel], metadata: Metadata) -> str:
    entries = []
    for index, camera in enumerate(cameras):
        entry: dict[str, Any] = {
            "model": camera.name,
            "params": _values(camera),
            "size": None if camera.size is None else list(camera.size),
        }
        if metadata.cameras and metadata.cameras[index]:
            entry["metadata"] = metadata.cameras[index]
        entries.append(entry)
    document: dict[str, Any] = {"format": "unicam", "version": _UNICAM_VERSION, "cameras": entries}
    if metadata.file:
        document["metadata"] = metadata.file
    return _dump_json(document, indent=2)


FORMAT = Format(
    name="unicam",
    title="unicam JSON",
    hint='unicam JSON ("format": "unicam")',
    detect=lambda document: document.get("format") == "unicam" and "'format': 'unicam'",
    read=_read_unicam,
    write=_write_unicam,
)
