"""unicam.calib end to end: the real tracker and bundle adjustment on rendered sequences.

A small Double Sphere sequence (128 x 96, supersampled) is calibrated from the size guess
alone, from Python and through ``python -m unicam calibrate`` on the EuRoC folders that
``unicam.synthetic.write_euroc`` writes, as a user would; the files written are read back.
Each refusal (too few frames, static frames, too little texture, no rotation) is checked
on a sequence made to have that defect: the test fails if a camera comes back.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from unicam import DS, io
from unicam.calib import (
    CalibrationOptions,
    NoRotation,
    PoorlyConstrained,
    StaticFrames,
    TooFewFrames,
    TooLittleTexture,
    calibrate,
    size_guess,
)
from unicam.calib.pipeline import mapping_jacobian
from unicam.convert import mapping_error
from unicam.synthetic import Room, render, render_sequence, trajectory, write_euroc

ROOT = Path(__file__).resolve().parents[1]
TRUTH = DS(70.0, 70.5, 63.2, 47.9, xi=-0.2, alpha=0.57, size=(128, 96), dtype=torch.float64)
#: the bound the small sequence's calibration must meet (it reaches about a tenth of it; the
#: size guess starts 20 px away)
BOUND = 0.15


@pytest.fixture(autouse=True)
def one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def sequence():
    return render_sequence(TRUTH, frames=48, seed=3, supersample=2, rotation=0.06)


@pytest.fixture(scope="module")
def calibrated(sequence):
    return calibrate(sequence.images, "ds")


def test_calibrate_recovers_the_camera_from_the_size_guess(calibrated):
    start = float(mapping_error(TRUTH, size_guess(DS, TRUTH.size)))
    error = float(mapping_error(TRUTH, calibrated.camera))
    assert start > 10 and error < BOUND, (start, error)
    report = calibrated.report
    assert calibrated.camera.size == TRUTH.size
    assert report.keyframes >= 6 and report.tracks >= 100
    assert report.reprojection_rms < 0.2
    # the covariance's prediction is of the order of the error found (not orders off)
    assert 0.0 < report.predicted_mapping_error < BOUND
    assert set(report.std) == set(DS.param_names) and all(v >= 0 for v in report.std.values())
    assert report.max_rotation > 30


def test_mapping_jacobian_predicts_the_mapping_error_of_a_small_change():
    M = mapping_jacobian(TRUTH, step=4)
    for delta in ([0.4, -0.3, 0.2, 0.1, 0.003, -0.002], [0.0, 0.0, 0.0, 0.0, 0.01, 0.0]):
        delta = torch.tensor(delta, dtype=torch.float64)
        moved = DS.from_params(TRUTH.params + delta, TRUTH.size)
        linear = float((M @ delta).pow(2).sum().div(M.shape[0] / 2).sqrt())
        exact = float(mapping_error(TRUTH, moved, step=4))
        assert abs(linear - exact) < 0.05 * exact


def run(*args: object) -> subprocess.CompletedProcess:
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    )
    return subprocess.run(
        [sys.executable, "-m", "unicam", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def test_command_line_on_a_euroc_folder(sequence, tmp_path):
    root = write_euroc(sequence, tmp_path / "MH_synthetic")
    out = tmp_path / "out"
    done = run("calibrate", root, "--model", "ds", "--out", out)
    assert done.returncode == 0, done.stderr
    camera = io.load(out / "calibration.json")
    assert isinstance(camera, DS) and camera.size == TRUTH.size
    assert float(mapping_error(TRUTH, camera)) < BOUND
    report = json.loads((out / "report.json").read_text())
    assert report["model"] == "ds" and report["frames"] == 48
    assert report["params"] == pytest.approx(
        dict(zip(DS.param_names, camera.params.tolist(), strict=True))
    )
    assert set(report["std"]) == set(DS.param_names)
    assert report["predicted_mapping_error"] < BOUND and report["seconds"] > 0
    assert (out / "tracks.png").stat().st_size > 1000
    assert "predicted mapping error" in done.stdout
    # the same frames as a folder of images, the calibration written as Basalt's JSON
    images = tmp_path / "images"
    images.mkdir()
    for index, name in enumerate(sorted(os.listdir(Path(root) / "mav0" / "cam0" / "data"))):
        os.link(Path(root) / "mav0" / "cam0" / "data" / name, images / f"frame{index}.png")
    done = run(
        "calibrate",
        images,
        "--model",
        "ds",
        "--out",
        tmp_path / "b",
        "--format",
        "basalt",
        "--no-picture",
    )
    assert done.returncode == 0, done.stderr
    basalt = io.load(tmp_path / "b" / "calibration.json", with_metadata=True)[1]
    assert basalt.format == "basalt"


# ------------------------------------------------------------------------------------------------
# refusals: each must raise (no camera), name the cause, and the command must exit 2


def refuses(frames, error, match, model="ds", options=None):
    with pytest.raises(error, match=match) as caught:
        calibrate(frames, model, options=options)
    return caught.value


def test_refuses_too_few_frames(sequence):
    refuses(sequence.images[:4], TooFewFrames, "too few frames: 4")


def test_refuses_static_frames():
    pose = trajectory(1, seed=3)[0]
    images, _, _ = render(TRUTH, pose, Room.generate(3), supersample=2)
    frames = images[None].expand(30, 1, 96, 128)
    # and with sensor noise: still static
    noisy = (
        frames + 0.004 * torch.randn(frames.shape, generator=torch.Generator().manual_seed(0))
    ).clamp(0, 1)
    for video in (frames, noisy):
        refuses(video, StaticFrames, "static")


def test_refuses_too_little_texture():
    room = Room.generate(3)
    blank = replace(room, amplitudes=torch.zeros_like(room.amplitudes))
    sequence = render_sequence(TRUTH, frames=20, seed=3, supersample=1, room=blank)
    refuses(sequence.images, TooLittleTexture, "too little texture")


def test_refuses_forward_motion_without_rotation():
    # straight ahead along the optical axis (4.8 m: enough flow for keyframes), no turn at all:
    # the focal length is not observable
    count = 40
    pose = trajectory(1, seed=3)[0]
    poses = pose.repeat(count, 1, 1)
    forward = pose[:3, 2]
    poses[:, :3, 3] = pose[:3, 3] - 2.2 * forward + torch.linspace(0, 4.8, count)[:, None] * forward
    images, _, _ = render(TRUTH, poses, Room.generate(3), supersample=2)
    error = refuses(images, NoRotation, "does not rotate")
    assert "largest rotation between keyframes" in str(error)


def test_refuses_an_uncertain_result(sequence):
    # a strict limit on the predicted mapping error turns a good calibration into a refusal
    options = CalibrationOptions(max_uncertainty=1e-6)
    refuses(sequence.images, PoorlyConstrained, "predicted mapping error", options=options)


def test_command_line_refusals_exit_2_and_write_no_calibration(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    pose = trajectory(1, seed=3)[0]
    image, _, _ = render(TRUTH, pose, Room.generate(3), supersample=1)
    import cv2

    for index in range(12):
        cv2.imwrite(
            str(frames / f"{index:03d}.png"), (image[0].numpy() * 255).round().astype(np.uint8)
        )
    out = tmp_path / "out"
    done = run("calibrate", frames, "--model", "ds", "--out", out)
    assert done.returncode == 2
    assert done.stderr.startswith("unicam: error: the frames are (nearly) static")
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (out / "calibration.json").exists()
    assert json.loads((out / "report.json").read_text())["refused"] == "static"
