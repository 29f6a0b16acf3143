"""The edges of the command line, the file readers and the learnable cameras: the last value a
limit admits and the first it refuses, tested on both sides (the mutation catalogue showed
that tests of far-off bad values alone let an off-by-one through)."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
import torch

from unicam import DS, UCM, io
from unicam.cli import main, parse_size
from unicam.learn import LearnableCamera

F64 = torch.float64


def test_size_limit_is_cv2_remaps():
    """cv2.remap refuses maps with a side of SHRT_MAX (32767) or more."""
    assert parse_size("32766x1") == (32766, 1)
    for text in ("32767x1", "1x32767"):
        with pytest.raises(argparse.ArgumentTypeError, match="too large"):
            parse_size(text)


@pytest.fixture
def small_ds(tmp_path):
    path = tmp_path / "ds.json"
    camera = DS(70.0, 70.0, 47.5, 31.5, xi=-0.2, alpha=0.57, size=(96, 64), dtype=F64)
    io.save(path, camera, format="basalt")
    return path, camera


@pytest.mark.parametrize("balance", ["0", "1"])
def test_balance_takes_both_ends(capsys, tmp_path, small_ds, balance):
    path, camera = small_ds
    out = tmp_path / "maps.npz"
    assert main(["rectify", str(path), "-o", str(out), "--balance", balance]) == 0, (
        capsys.readouterr()
    )
    assert f"(--balance {balance})" in capsys.readouterr().out
    from unicam.rectify import pinhole_for

    with np.load(out) as maps:
        np.testing.assert_allclose(maps["K"], pinhole_for(camera, balance=float(balance)).K.numpy())


def test_camera_index_one_past_the_last(capsys, tmp_path, small_ds):
    path, _ = small_ds
    status = main(["rectify", str(path), "-o", str(tmp_path / "m.npz"), "--camera", "1"])
    assert status == 2
    assert "--camera 1: " in capsys.readouterr().err


def test_resolution_of_zero_pixels_is_named(tmp_path):
    document = {
        "value0": {
            "intrinsics": [
                {
                    "camera_type": "ucm",
                    "intrinsics": {
                        "fx": 235.4,
                        "fy": 245.1,
                        "cx": 186.5,
                        "cy": 132.6,
                        "alpha": 0.65,
                    },
                }
            ],
            "resolution": [[0, 256]],
        }
    }
    path = tmp_path / "calib.json"
    path.write_text(json.dumps(document))
    with pytest.raises(io.CalibrationError) as error:
        io.load(path)
    assert error.value.field == "value0.resolution[0]"
    assert "two positive integers" in error.value.message


def test_interval_parameters_stay_inside_open_bounds_in_float32():
    """xi in [-1, 1] and alpha in [0, 1] are closed, but a learned value sits strictly inside:
    float32's sigmoid would round onto the end (exactly 1.0 from z = 17 on)."""
    learnable = LearnableCamera.from_size(DS, (96, 64))
    for value in (25.0, -25.0):
        with torch.no_grad():
            learnable.raw.fill_(value * 1e4)
        xi, alpha = learnable.values()[4:].tolist()
        assert -1 < xi < 1 and 0 < alpha < 1


def test_prior_of_another_size_is_resized():
    prior = UCM(460.0, 459.0, 365.5, 249.5, alpha=0.6, size=(752, 480), dtype=F64)
    learnable = LearnableCamera.from_camera(prior, (376, 240))
    expected = prior.resize((376, 240))
    assert learnable.camera().allclose(expected, rtol=1e-6)


def test_panorama_domains_end_at_their_angles():
    """Longitude in [-pi, pi] (and latitude in [-pi/2, pi/2]): just inside valid, just outside
    not, on both sides."""
    from unicam import Cylindrical, Equirectangular

    f, cx, cy = 100.0, 320.0, 240.0
    cylinder = Cylindrical(f, f, cx, cy, dtype=F64)
    pano = Equirectangular(f, f, cx, cy, dtype=F64)
    for angle, expected in ((np.pi - 1e-9, True), (np.pi + 1e-6, False)):
        u = torch.tensor([cx + f * angle, cx - f * angle], dtype=F64)
        pixels = torch.stack((u, torch.full_like(u, cy)), -1)
        assert cylinder.unproject(pixels)[1].tolist() == [expected] * 2
        assert pano.unproject(pixels)[1].tolist() == [expected] * 2
    for angle, expected in ((np.pi / 2 - 1e-9, True), (np.pi / 2 + 1e-6, False)):
        v = torch.tensor([cy + f * angle, cy - f * angle], dtype=F64)
        pixels = torch.stack((torch.full_like(v, cx), v), -1)
        assert pano.unproject(pixels)[1].tolist() == [expected] * 2


def test_depth_of_a_turned_camera_is_the_range_to_the_walls():
    """Depth through a rotated camera (T_world_cam turns camera rays into the world by R):
    the distance along R ray to the first wall of an empty room, by the slab formula here."""
    from unicam import Pinhole
    from unicam.geometry import so3_exp
    from unicam.synthetic import Room, render

    half = np.array([4.0, 2.5, 3.0])
    room = Room.generate(0, boxes=0, half=tuple(half))
    camera = Pinhole(20.0, 20.0, 23.5, 15.5, size=(48, 32))
    pose = torch.eye(4, dtype=F64)
    pose[:3, :3] = so3_exp(torch.tensor([0.3, 0.9, -0.2], dtype=F64))
    pose[:3, 3] = torch.tensor([0.5, -0.2, 1.0], dtype=F64)
    _, depth, valid = render(camera, pose, room, supersample=1)
    pixels = torch.tensor([[23.0, 15.0], [0.0, 0.0], [47.0, 31.0], [40.0, 5.0]])
    rays, _ = camera.unproject(pixels)
    world = rays.double().numpy() @ pose[:3, :3].numpy().T
    origin = pose[:3, 3].numpy()
    with np.errstate(divide="ignore"):
        exits = np.maximum((half - origin) / world, (-half - origin) / world)
    expected = exits.min(-1)
    got = depth[0, pixels[:, 1].long(), pixels[:, 0].long()].double().numpy()
    assert valid.all()
    np.testing.assert_allclose(got, expected, rtol=1e-5)
