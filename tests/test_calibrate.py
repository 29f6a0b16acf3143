"""unicam.calib end to end: the real tracker and bundle adjustment on rendered sequences.

A small Double Sphere sequence (128 x 96, supersampled) is calibrated from the size guess
alone through ``python -m unicam calibrate`` on the EuRoC folders that
``unicam.synthetic.write_euroc`` writes, as a user would, and again from a video file; the
files written are read back. (``calibrate``'s own docstring example runs it from Python.)
The tracks are checked against the renderer's depth and poses, the frame readers against the
frames written. Each refusal (too few frames, static frames, too little texture, no rotation,
too uncertain) is checked on a sequence made to have that defect: the test fails if a camera
comes back.
"""

from __future__ import annotations

import functools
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
    Tracks,
    calibrate,
    size_guess,
)
from unicam.calib.pipeline import _parallax, mapping_jacobian
from unicam.convert import mapping_error
from unicam.synthetic import Room, render, render_sequence, trajectory, write_euroc

ROOT = Path(__file__).resolve().parents[1]
TRUTH = DS(70.0, 70.5, 63.2, 47.9, xi=-0.2, alpha=0.57, size=(128, 96), dtype=torch.float64)
#: the bound the small sequence's calibration must meet (it reaches about a tenth of it; the
#: size guess starts 20 px away)
BOUND = 0.15
F64 = torch.float64


@pytest.fixture(autouse=True)
def one_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="module")
def sequence():
    return render_sequence(TRUTH, frames=48, seed=3, supersample=2, rotation=0.06)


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


@pytest.fixture(scope="module")
def euroc(sequence, tmp_path_factory):
    return write_euroc(sequence, tmp_path_factory.mktemp("euroc") / "MH_synthetic")


@pytest.fixture(scope="module")
def from_the_command_line(euroc, tmp_path_factory):
    out = tmp_path_factory.mktemp("calibrated") / "out"
    return run("calibrate", euroc, "--model", "ds", "--out", out), out


def test_command_line_calibrates_a_euroc_folder_from_the_size_guess(from_the_command_line):
    done, out = from_the_command_line
    assert done.returncode == 0, done.stderr
    camera = io.load(out / "calibration.json")
    assert isinstance(camera, DS) and camera.size == TRUTH.size
    start = float(mapping_error(TRUTH, size_guess(DS, TRUTH.size)))
    error = float(mapping_error(TRUTH, camera))
    assert start > 10 and error < BOUND, (start, error)
    report = json.loads((out / "report.json").read_text())
    assert report["model"] == "ds" and report["frames"] == 48 and report["size"] == [128, 96]
    assert report["params"] == pytest.approx(
        dict(zip(DS.param_names, camera.params.tolist(), strict=True))
    )
    assert report["keyframes"] >= 6 and report["tracks"] >= 100
    assert report["observations"] >= 4 * report["tracks"]
    assert report["reprojection_rms"] < 0.2
    assert report["max_rotation"] > 30 and report["seconds"] > 0
    # each parameter's standard deviation, and the covariance's prediction of the mapping
    # error of the order of the error found (not orders off)
    assert set(report["std"]) == set(DS.param_names)
    assert all(v >= 0 for v in report["std"].values()) and report["std"]["fx"] > 0
    assert 0.0 < report["predicted_mapping_error"] < BOUND
    assert (out / "tracks.png").stat().st_size > 1000
    assert "predicted mapping error" in done.stdout
    assert f"wrote {out / 'calibration.json'}" in done.stdout
    # a translating, turning camera: nothing to flag
    assert report["reliable"] is True and report["warnings"] == [], report["warnings"]
    assert report["parallax"] > CalibrationOptions().min_parallax_ratio * report["parallax_noise"]
    assert "UNRELIABLE" not in done.stdout and "warning" not in done.stdout


def test_command_line_calibrates_a_video_and_writes_kalibr(sequence, tmp_path):
    import cv2

    video = tmp_path / "walk.avi"  # FFV1: lossless
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 20, TRUTH.size, False)
    for image in as_uint8(sequence.images):
        writer.write(image)
    writer.release()
    out = tmp_path / "out"
    done = run("calibrate", video, "--model", "ds", "--out", out, "--format", "kalibr",
               "--max-frames", 40, "--no-picture", "--quiet")  # fmt: skip
    assert done.returncode == 0, done.stderr
    camera, metadata = io.load(out / "calibration.yaml", with_metadata=True)
    assert metadata.format == "kalibr" and isinstance(camera, DS) and camera.size == TRUTH.size
    assert float(mapping_error(TRUTH, camera)) < BOUND
    assert json.loads((out / "report.json").read_text())["frames"] == 40
    assert not (out / "tracks.png").exists()


def test_command_line_says_which_extra_to_install_without_opencv(euroc, tmp_path):
    # OpenCV made unimportable, as on an install without the calib extra
    code = "import sys; sys.modules['cv2'] = None; from unicam.cli import main; sys.exit(main())"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    done = subprocess.run(
        [sys.executable, "-c", code, "calibrate", str(euroc), "--model", "ds", "--out",
         str(tmp_path / "out")],
        capture_output=True, text=True, env=env, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert "pip install unicam[calib]" in done.stderr


def as_uint8(images: torch.Tensor) -> np.ndarray:
    return (images[:, 0] * 255).round().clamp(0, 255).to(torch.uint8).numpy()


def test_frame_readers_return_the_frames_written(sequence, euroc, tmp_path):
    import cv2

    from unicam.calib import open_frames

    frames = as_uint8(sequence.images)
    source = open_frames(euroc)
    assert source.kind == "euroc" and len(source) == 48
    assert np.array_equal(np.stack(list(source)), frames)
    # a folder of images, in natural order (frame2 before frame10), every 3rd, at most 5
    folder = tmp_path / "images"
    folder.mkdir()
    for index, image in enumerate(frames[:20]):
        cv2.imwrite(str(folder / f"frame{index}.png"), image)
    source = open_frames(folder, step=3, limit=5)
    assert source.kind == "images"
    assert np.array_equal(np.stack(list(source)), frames[:15:3])
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 20, TRUTH.size, False)
    for image in frames[:10]:
        writer.write(image)
    writer.release()
    source = open_frames(video)
    assert source.kind == "video"
    assert np.array_equal(np.stack(list(source)), frames[:10])
    with pytest.raises(ValueError, match="no-such"):
        open_frames(tmp_path / "no-such")


def test_tracks_follow_the_scene_points(sequence):
    # every track's first observation, lifted to 3D with the renderer's range and pose and
    # projected into the track's other keyframes through the true camera, lands on it
    from unicam.calib import track

    tracks = track(as_uint8(sequence.images))
    pixel, frame = torch.from_numpy(tracks.pixel), torch.from_numpy(tracks.keyframes)
    track_of, keyframe = torch.from_numpy(tracks.track), torch.from_numpy(tracks.keyframe)
    order = torch.argsort(track_of * (len(frame) + 1) + keyframe)
    first = torch.zeros(tracks.count, dtype=torch.long)
    first[track_of[order].flip(0)] = order.flip(0)  # the earliest observation of each
    birth = first[track_of]
    a, b = frame[keyframe[birth]], frame[keyframe]
    depth = sequence.depth[:, 0].double()
    ranges, spread = sample_depth(depth, a, pixel[birth])
    rays, _ = TRUTH.unproject(pixel[birth])
    poses = sequence.poses
    world = (poses[a, :3, :3] @ (rays * ranges[:, None])[..., None])[..., 0] + poses[a, :3, 3]
    inverse = torch.linalg.inv(poses[b])
    seen = (inverse[:, :3, :3] @ world[..., None])[..., 0] + inverse[:, :3, 3]
    projected, valid = TRUTH.project(seen)
    error = (projected - pixel).norm(dim=-1)
    # not the birth itself, nor a point on a depth edge (where the range is ill-defined)
    checked = (birth != torch.arange(len(birth))) & valid & (spread < 0.02)
    assert int(checked.sum()) > 1000
    assert float(error[checked].median()) < 0.05
    assert float(error[checked].quantile(0.9)) < 0.12


def sample_depth(depth: torch.Tensor, frame: torch.Tensor, pixel: torch.Tensor):
    """Bilinear range at ``pixel`` in ``depth[frame]`` and its relative spread 0.7 px around."""
    height, width = depth.shape[-2:]
    offsets = pixel.new_tensor([[0, 0], [0.7, 0], [-0.7, 0], [0, 0.7], [0, -0.7]])
    at = pixel[:, None] + offsets
    grid = torch.stack(((2 * at[..., 0] + 1) / width - 1, (2 * at[..., 1] + 1) / height - 1), -1)
    values = torch.nn.functional.grid_sample(
        depth[frame][:, None], grid[:, None], align_corners=False
    )[:, 0, 0]
    spread = (values.amax(-1) - values.amin(-1)) / values.amin(-1).clamp(min=1e-9)
    return values[:, 0], spread


# ------------------------------------------------------------------------------------------------
# refusals: each must raise (no camera), name the cause, and the command must exit 2


def refuses(frames, error, match, model="ds", options=None):
    with pytest.raises(error, match=match) as caught:
        calibrate(frames, model, options=options)
    return caught.value


@functools.cache  # rendered once for the Python and the command-line refusals
def forward_frames() -> torch.Tensor:
    """Straight ahead along the optical axis (4.8 m: enough flow for keyframes), no turn at
    all: the focal length is not observable."""
    count = 40
    pose = trajectory(1, seed=3)[0]
    poses = pose.repeat(count, 1, 1)
    forward = pose[:3, 2]
    poses[:, :3, 3] = pose[:3, 3] - 2.2 * forward + torch.linspace(0, 4.8, count)[:, None] * forward
    images, _, _ = render(TRUTH, poses, Room.generate(3), supersample=2)
    return images


@functools.cache
def static_frames(count: int = 30) -> torch.Tensor:
    pose = trajectory(1, seed=3)[0]
    images, _, _ = render(TRUTH, pose, Room.generate(3), supersample=2)
    return images[None].expand(count, 1, 96, 128)


@functools.cache
def blank_frames() -> torch.Tensor:
    room = Room.generate(3)
    blank = replace(room, amplitudes=torch.zeros_like(room.amplitudes))
    return render_sequence(TRUTH, frames=20, seed=3, supersample=1, room=blank).images


def test_refuses_too_few_frames(sequence):
    refuses(sequence.images[:4], TooFewFrames, "too few frames: 4")


def test_refuses_static_frames():
    frames = static_frames()
    # and with sensor noise: still static
    noisy = (
        frames + 0.004 * torch.randn(frames.shape, generator=torch.Generator().manual_seed(0))
    ).clamp(0, 1)
    for video in (frames, noisy):
        refuses(video, StaticFrames, "static")


def test_refuses_too_little_texture():
    refuses(blank_frames(), TooLittleTexture, "too little texture")


def test_refuses_forward_motion_without_rotation():
    error = refuses(forward_frames(), NoRotation, "does not rotate")
    assert "largest rotation between keyframes" in str(error)


def test_refuses_an_uncertain_result(sequence):
    # a strict limit on the predicted mapping error turns a calibration into a refusal (a
    # short piece of the sequence: its result does not matter)
    options = CalibrationOptions(max_uncertainty=1e-6, iterations=10)
    refuses(sequence.images[:24], PoorlyConstrained, "predicted mapping error", options=options)


@pytest.mark.parametrize(
    "cause, frames, message",
    [
        ("too_few_frames", lambda: static_frames(4), "too few frames: 4"),
        ("static", static_frames, "the frames are (nearly) static"),
        ("too_little_texture", blank_frames, "too little texture"),
        ("no_rotation", forward_frames, "the camera does not rotate"),
    ],
)
def test_command_line_refusals_exit_2_and_write_no_calibration(tmp_path, cause, frames, message):
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir()
    for index, image in enumerate(as_uint8(frames())):
        cv2.imwrite(str(folder / f"{index:03d}.png"), image)
    out = tmp_path / "out"
    done = run("calibrate", folder, "--model", "ds", "--out", out)
    assert done.returncode == 2, done.stdout
    assert done.stderr.startswith(f"unicam: error: {message}")
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (out / "calibration.json").exists()
    assert json.loads((out / "report.json").read_text())["refused"] == cause


# ------------------------------------------------------------------------------------------------
# the degeneracy check: results the frames cannot vouch for are flagged


def synthetic_tracks(translation: float, noise: float = 0.03) -> Tracks:
    """Exact tracks of 300 points 2 or 4.5 m away seen by ``TRUTH`` along a turning path
    (``translation`` m a keyframe sideways), with Gaussian pixel noise: no renderer, no
    tracker."""
    from unicam.calib.geometry import so3_exp

    g = torch.Generator().manual_seed(0)
    direction = torch.nn.functional.normalize(torch.randn(600, 3, generator=g, dtype=F64), dim=-1)
    direction[:, 2] = direction[:, 2].abs() + 0.8
    direction = direction / direction.norm(dim=-1, keepdim=True)
    # piecewise-constant depth, as walls and boxes: neighbours mostly at one depth, so only
    # the edges between the pieces show parallax
    stripe = torch.floor(direction[:, 0] * 6) % 2
    points = direction * (2.0 + 2.5 * stripe)[:, None]
    K = 16
    steps = torch.arange(K, dtype=F64)[:, None]
    R = so3_exp(torch.cat([0.03 * steps, 0.02 * steps, 0.01 * steps], dim=-1))
    centres = torch.cat([translation * steps, 0.3 * translation * steps, 0 * steps], dim=-1)
    in_camera = (R[:, None] @ (points[None] - centres[:, None])[..., None])[..., 0]
    pixel, valid = TRUTH.project(in_camera)
    pixel = pixel + noise * torch.randn(pixel.shape, generator=g, dtype=F64)
    width, height = TRUTH.size
    inside = (pixel[..., 0] > 0) & (pixel[..., 0] < width - 1) & (pixel[..., 1] > 0)
    seen = valid & inside & (pixel[..., 1] < height - 1)
    keyframe, track_id = torch.nonzero(seen, as_tuple=True)
    n = keyframe.numel()
    return Tracks(
        size=TRUTH.size, frames=K, keyframes=np.arange(K), track=track_id.numpy(),
        keyframe=keyframe.numpy(), pixel=pixel[keyframe, track_id].numpy(),
        quality=np.ones(n), detected=np.zeros(K), alive=np.zeros(K), motion=np.zeros(K),
        frame_motion=np.zeros(K),
    )  # fmt: skip


def test_parallax_sees_translation_and_not_rotation():
    # the tracks' parallax is the noise for a pure rotation (whatever the camera turns) and
    # grows with the translation; the noise floor is of the pixel noise's order
    ratios = []
    for translation in (0.0, 0.005, 0.05):
        parallax, noise = _parallax(synthetic_tracks(translation))
        assert 0.01 < noise < 0.5, (translation, noise)
        ratios.append(parallax / noise)
    assert ratios[0] < CalibrationOptions().min_parallax_ratio < ratios[2], ratios
    assert ratios[0] < ratios[1] < ratios[2], ratios


def test_flags_a_camera_that_only_rotates():
    # a DS camera turning on the spot: the calibrator ends pixels off (the points' depths
    # traded for the intrinsics) with a small residual; the report says not to trust it
    frames = render_sequence(TRUTH, frames=48, seed=3, supersample=2, rotation=0.06, translation=0)
    options = CalibrationOptions(max_uncertainty=None)
    report = calibrate(frames.images, "ds", options=options).report
    assert not report.reliable and report.warnings, report.summary()
    assert report.parallax < options.min_parallax_ratio * report.parallax_noise
    assert "UNRELIABLE" in report.summary()


def test_flags_a_calibration_from_few_tracks(sequence):
    from unicam.calib import calibrate_tracks, track

    tracks = track(as_uint8(sequence.images))
    few = tracks.subset(tracks.track < 60)
    report = calibrate_tracks(few, "ds", options=CalibrationOptions(max_uncertainty=None)).report
    assert report.tracks < 100
    assert not report.reliable
    assert any("tracks in the final adjustment" in w for w in report.warnings), report.warnings
