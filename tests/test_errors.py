"""Bad input raises a clear error that names the argument and what was expected."""

import numpy as np
import pytest
import torch

from models_spec import F64, SPEC_IDS, SPECS
from unicam import DS, EUCM, UCM, Pinhole, get_model


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_wrong_last_dimension(spec):
    camera = spec.model(*spec.euroc)
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\), got \(5, 2\)"):
        camera.project(torch.zeros(5, 2))
    with pytest.raises(ValueError, match=r"pixels must have shape \(\.\.\., 2\), got \(5, 3\)"):
        camera.unproject(torch.zeros(5, 3))
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\), got \(\)"):
        camera.project(torch.tensor(1.0))


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_non_floating_and_non_tensor_inputs(spec):
    camera = spec.model(*spec.euroc)
    with pytest.raises(TypeError, match="points must be a floating tensor, got dtype torch.int64"):
        camera.project(torch.zeros(5, 3, dtype=torch.int64))
    with pytest.raises(TypeError, match="pixels must be a torch.Tensor, got list"):
        camera.unproject([[1.0, 2.0]])
    with pytest.raises(TypeError, match="points must be a torch.Tensor, got ndarray"):
        camera.project(np.zeros((5, 3)))
    with pytest.raises(TypeError, match="params must be a floating tensor"):
        spec.model.from_params(torch.tensor(spec.euroc).long())
    with pytest.raises(
        TypeError, match="fx must be a float or a floating tensor, got dtype torch.int64"
    ):
        spec.model(torch.tensor(300), *spec.euroc[1:])


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_wrong_parameter_count(spec):
    count = len(spec.model.param_names)
    with pytest.raises(ValueError, match=rf"must have shape \(\*B, {count}\) in the order"):
        spec.model.from_params(torch.zeros(2, count + 1))
    with pytest.raises(TypeError, match=rf"takes {count} parameters"):
        spec.model(*spec.euroc, 1.0)


BAD_VALUES = [
    (Pinhole, "fx", 0.0, "fx must be > 0, got 0"),
    (Pinhole, "fy", -1.0, "fy must be > 0, got -1"),
    (Pinhole, "cx", float("nan"), "cx must be finite, got nan"),
    (Pinhole, "fx", float("inf"), "fx must be > 0, got inf"),
    (UCM, "alpha", -0.1, r"alpha must be in \[0, 1\], got -0.1"),
    (UCM, "alpha", 1.5, r"alpha must be in \[0, 1\], got 1.5"),
    (EUCM, "beta", 0.0, "beta must be > 0, got 0"),
    (EUCM, "beta", -2.0, "beta must be > 0, got -2"),
    (EUCM, "alpha", 1.01, r"alpha must be in \[0, 1\]"),
    (DS, "xi", 1.5, r"xi must be in \[-1, 1\], got 1.5"),
    (DS, "xi", -1.01, r"xi must be in \[-1, 1\], got -1.01"),
    (DS, "alpha", 2.0, r"alpha must be in \[0, 1\], got 2"),
]


@pytest.mark.parametrize(("model", "name", "value", "message"), BAD_VALUES)
def test_parameters_outside_their_bounds(model, name, value, message):
    spec = next(s for s in SPECS if s.model is model)
    values = dict(zip(model.param_names, spec.euroc, strict=True))
    values[name] = value
    with pytest.raises(ValueError, match=f"{model.__name__} parameter {message}"):
        model(**values)
    params = torch.tensor([list(spec.euroc)] * 3, dtype=F64)
    params[2, model.param_names.index(name)] = value
    with pytest.raises(ValueError, match=rf"{message}.* at batch index \(2,\)"):
        model.from_params(params)


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_bounds_are_inclusive_where_the_model_is_defined(spec):
    """alpha in [0, 1] and xi in [-1, 1] include their ends (design.md)."""
    for name, bound in spec.model.bounds.items():
        for end in (bound.low, bound.high):
            if np.isfinite(end) and not (bound.low_open and end == bound.low):
                values = dict(zip(spec.model.param_names, spec.euroc, strict=True))
                values[name] = end
                spec.model(**values)


def test_parameter_shapes_that_do_not_broadcast():
    with pytest.raises(
        ValueError, match=r"parameter shapes do not broadcast: fx=\(3,\), fy=\(2,\)"
    ):
        Pinhole(torch.ones(3), torch.ones(2), 0.0, 0.0)


def test_bad_sizes():
    for size in [(640,), (640, 0), (640.5, 480), "640x480", (True, 480)]:
        with pytest.raises(ValueError, match="size must be"):
            Pinhole(300.0, 300.0, 320.0, 240.0, size=size)


def test_unknown_model_name():
    assert get_model("EUCM") is EUCM
    with pytest.raises(
        ValueError, match=r"unknown camera model 'kb9'; expected one of \['cylindrical', 'ds'"
    ):
        get_model("kb9")


def test_operations_that_need_a_size_say_so():
    camera = Pinhole(300.0, 300.0, 320.0, 240.0)
    for call in (
        lambda: camera.flip(),
        lambda: camera.in_image(torch.zeros(2)),
        lambda: camera.fov(),
    ):
        with pytest.raises(ValueError, match=r"needs the image size: pass size=\(width, height\)"):
            call()


def test_depth_arguments():
    camera = Pinhole(300.0, 300.0, 320.0, 240.0)
    with pytest.raises(ValueError, match="kind must be 'z' or 'range', got 'depth'"):
        camera.unproject_depth(torch.zeros(4, 2), torch.ones(4), kind="depth")
    with pytest.raises(ValueError, match=r"depth of shape \(3,\) does not broadcast"):
        camera.unproject_depth(torch.zeros(4, 2), torch.ones(3))
    with pytest.raises(TypeError, match="depth must be a floating torch.Tensor"):
        camera.unproject_depth(torch.zeros(4, 2), 1.0)


def test_scale_and_crop_arguments():
    camera = Pinhole(300.0, 300.0, 320.0, 240.0, size=(640, 480))
    with pytest.raises(ValueError, match="factor must be positive"):
        camera.scale(0.0)
    with pytest.raises(ValueError, match=r"use resize\(\(width, height\)\)"):
        camera.scale(0.33)
    with pytest.raises(ValueError, match="lies outside the image"):
        camera.crop((600, 0), (100, 100))
    with pytest.raises(ValueError, match="axis must be 'x' or 'y'"):
        camera.flip(axis="z")


def test_indexing_a_single_camera():
    camera = Pinhole(300.0, 300.0, 320.0, 240.0)
    with pytest.raises(IndexError, match="a single camera"):
        camera[0]
    with pytest.raises(TypeError, match="has no len"):
        len(camera)
    with pytest.raises(IndexError, match=r"camera batch of shape \(2,\)"):
        Pinhole(torch.ones(2), 1.0, 0.0, 0.0)[5]
    with pytest.raises(AttributeError, match="has no attribute 'alpha'"):
        _ = camera.alpha
