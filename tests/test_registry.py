"""The registry is the single source of truth: every model in it is complete, and every table
that mentions models (file formats, embeddings, generic test specs, references, mutation
catalogue, docs) is derived from it or checked against it here. A model missing anywhere fails.
The checklist these tests enforce is in the docstring of unicam/models/__init__.py."""

from __future__ import annotations

import functools
import importlib.util
import inspect
import math
import sys
from pathlib import Path

import pytest
import torch

import unicam
from models_spec import SPEC_IDS
from unicam import MODELS, CameraModel, get_model, io
from unicam.convert import EMBEDDINGS, embed

ROOT = Path(__file__).parent.parent
# Panoramic destinations have no generic Spec (their domain is the whole sphere, not a cone
# and a disk); tests/test_panoramic.py is their generic test instead.
PANORAMIC = {"equirectangular": "Equirectangular", "cylindrical": "Cylindrical"}
IDS = sorted(MODELS)


@functools.cache
def _module(path: Path):
    name = f"_registry_{path.parent.name}_{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _example(model: type[CameraModel]) -> CameraModel:
    """A valid camera of ``model`` with every parameter away from special values."""
    extra = []
    for name in model.param_names[4:]:
        bound = model.bound(name)
        if math.isfinite(bound.low) and math.isfinite(bound.high):
            extra.append(bound.low + 0.37 * (bound.high - bound.low))
        elif math.isfinite(bound.low):
            extra.append(bound.low + 1.3)
        else:
            extra.append(0.013 * (len(extra) + 1))
    return model(301.0, 302.0, 320.5, 240.5, *extra, size=(640, 480), dtype=torch.float64)


@pytest.mark.parametrize("name", IDS)
def test_model_declaration(name):
    model = MODELS[name]
    assert model.name == name and get_model(name) is model and get_model(name.upper()) is model
    assert model.param_names[:4] == ("fx", "fy", "cx", "cy")
    assert len(set(model.param_names)) == len(model.param_names)
    assert set(model.bounds) <= set(model.param_names)
    for axis, names in model.odd_under_flip.items():
        assert axis in ("x", "y") and set(names) <= set(model.param_names)
    # the parameters are spelt once: the constructor's signature comes from param_names
    signature = inspect.signature(model)
    assert tuple(signature.parameters)[: len(model.param_names)] == model.param_names
    camera = _example(model)
    named = model(**dict(zip(model.param_names, camera.params.tolist(), strict=True)))
    torch.testing.assert_close(named.params, camera.params.float())
    assert model.__doc__ and ">>>" in model.__doc__, "a docstring with an example"


def test_constructor_errors_name_the_parameter():
    with pytest.raises(TypeError, match="DS is missing parameter\\(s\\) alpha"):
        unicam.DS(1.0, 1.0, 0.0, 0.0, xi=0.1)
    with pytest.raises(TypeError, match="DS has no parameter 'beta'"):
        unicam.DS(1.0, 1.0, 0.0, 0.0, 0.1, 0.5, beta=1.0)
    with pytest.raises(TypeError, match="got parameter 'xi' twice"):
        unicam.DS(1.0, 1.0, 0.0, 0.0, 0.1, 0.5, xi=0.1)
    with pytest.raises(TypeError, match="UCM takes 5 parameters"):
        unicam.UCM(1.0, 1.0, 0.0, 0.0)


@pytest.mark.parametrize("name", IDS)
def test_model_is_in_every_table_of_the_tests_and_docs(name):
    model = MODELS[name]
    if name in PANORAMIC:
        text = (ROOT / "tests" / "test_panoramic.py").read_text()
        assert PANORAMIC[name] in text, f"{name}: no test in tests/test_panoramic.py"
    else:
        assert name in SPEC_IDS, f"{name}: no Spec in tests/models_spec.py"
        naive = _module(ROOT / "benchmarks" / "naive.py")
        for what in ("project", "unproject"):
            assert hasattr(naive, f"{name}_{what}"), f"{name}: no reference in benchmarks/naive.py"
    test_io = _module(ROOT / "tests" / "test_io.py")
    assert name in test_io.EXAMPLES, f"{name}: no example calibration in tests/test_io.py"
    catalogue = _module(ROOT / "mutation" / "catalogue.py")
    path = inspect.getsourcefile(model)
    assert Path(path).relative_to(ROOT).as_posix() in catalogue.TESTS, "mutation/catalogue.py"
    api = (ROOT / "docs" / "api.md").read_text()
    assert f"::: unicam.{model.__name__}" in api, f"{name}: not in docs/api.md"
    assert getattr(unicam, model.__name__) is model, "exported by unicam"


def test_every_spec_and_example_is_a_registered_model():
    assert set(SPEC_IDS) <= set(MODELS)
    assert set(_module(ROOT / "tests" / "test_io.py").EXAMPLES) <= set(MODELS)


# ------------------------------------------------------------------------------------------------
# file formats: the models' FileForm declarations against io's tables and the tests' lists


# each format's key length (the format's names of a model)
KEY_LENGTH = {"basalt": 1, "kalibr": 2, "euroc": 2, "colmap": 1, "camodocal": 1}
KEY_LENGTH.update(orbslam3=1, ros=1, nerfstudio=1)
FORMATS = tuple(KEY_LENGTH)


def _declared(format: str) -> list[str]:
    """The registered models with a form in ``format``."""
    return [m.name for m in MODELS.values() if any(f.format == format for f in m.files)]


def _all_forms():
    for model in MODELS.values():
        yield model.name, model.param_names, model.files


def test_file_forms_are_well_formed():
    claimants, seen = {}, set()
    for name, params, forms in _all_forms():
        for form in forms:
            assert form.format in FORMATS, (name, form.format)
            assert len(form.key) == KEY_LENGTH[form.format], (name, form)
            assert (name, form.format, form.key) not in seen, f"{form.key} twice in {name}"
            seen.add((name, form.format, form.key))
            claimants.setdefault((form.format, form.key), []).append(form)
            if form.to_unicam is None:  # a renaming (and fixed values)
                names = form.intrinsics + form.distortion or params
                names = {"fx", "fy", *names} - {"f"} if "f" in names else set(names)
                assert names | set(form.fixed) >= set(params), (name, form)
                assert names - set(form.fixed) <= set(params), (name, form)
    for key, forms in claimants.items():
        if len(forms) < 2:
            continue
        # a key claimed by several models: the same layout, and every claimant but the last
        # narrowed by fixed values (else the later ones could never be read)
        layouts = {form.intrinsics + form.distortion for form in forms}
        assert len(layouts) == 1, (key, layouts)
        assert all(form.fixed for form in forms[:-1]), key


@pytest.mark.parametrize(
    "format", ["basalt", "kalibr", "colmap", "camodocal", "orbslam3", "ros", "nerfstudio"]
)
def test_io_writes_and_reads_every_declared_model(tmp_path, format):
    test_io = _module(ROOT / "tests" / "test_io.py")
    # the tests' own list is written by hand: a model that declares a form it lacks fails
    assert sorted(test_io.FORMAT_MODELS[format]) == sorted(_declared(format))
    for name in _declared(format):
        camera = test_io.holdable(_example(MODELS[name]), format)
        path = tmp_path / f"{name}.{format}"
        io.save(path, camera, format=format)
        loaded = io.load(path)
        assert type(loaded) is type(camera)
        torch.testing.assert_close(loaded.params, camera.params, rtol=1e-14, atol=0)
    refused = [m for m in MODELS if m not in _declared(format)]
    for name in refused:
        with pytest.raises(ValueError, match="cannot hold|no camera_type"):
            io.save(tmp_path / "x", _example(MODELS[name]), format=format)


def test_unicam_format_holds_every_model(tmp_path):
    for model in MODELS.values():
        camera = _example(model)
        io.save(tmp_path / "c.json", camera)
        assert io.load(tmp_path / "c.json").allclose(camera, rtol=0, atol=0)


def test_io_follows_the_registry(tmp_path, monkeypatch):
    """io has no table of its own: a model taken out of the registry is unknown to it."""
    camera = _example(MODELS["ds"])
    io.save(tmp_path / "ds.json", camera, format="basalt")
    # (a copy: deleting from the registry and putting back would change its order)
    monkeypatch.setattr(unicam.models, "MODELS", {k: v for k, v in MODELS.items() if k != "ds"})
    with pytest.raises(io.CalibrationError, match="camera_type 'ds' is unknown"):
        io.load(tmp_path / "ds.json")


# ------------------------------------------------------------------------------------------------
# embeddings


def test_special_cases_are_well_formed_and_embed_both_ways():
    pairs = set()
    for general in MODELS.values():
        for case in general.special_cases:
            special = get_model(case.model)
            assert set(case.values) <= set(general.param_names)
            assert set(case.free) <= set(case.values)
            shared = [n for n in general.param_names if n not in case.values]
            assert sorted(shared) == sorted(special.param_names), (general.name, case)
            pairs |= {(special.name, general.name), (general.name, special.name)}
            # up and back down: the same camera
            up = embed(_example(special), general)
            assert up is not None and embed(up, special).allclose(_example(special))
    assert set(EMBEDDINGS) == pairs


def test_every_format_and_file_model_is_in_the_docs_table():
    """docs/calibration-files.md's table names every format and every name a format has for a
    camera (the models' forms)."""
    from unicam.io._common import _table

    text = (ROOT / "docs" / "calibration-files.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    for format in io.READS:
        assert f'`"{format}"`' in text, f"format {format!r} missing from the first table"
    for format in KEY_LENGTH:
        for key in _table(format):
            spelled = " + ".join(f"`{part}`" for part in key)
            named = [row for row in rows if row.split("|")[1].strip().startswith(format[:6])]
            assert any(
                spelled in row or all(f"`{part}`" in row for part in key) for row in named
            ), f"{format} {key} missing from docs/calibration-files.md's table"
