"""The trainer's default start (the geometric calibrator on the same frames) and its guard (the
reprojection error of held-out tracks), end to end on a small synthetic sequence."""

import csv
import json
import math
import os

import pytest
import torch

pytest.importorskip("kornia")
pytest.importorskip("PIL")
pytest.importorskip("cv2")

from trainer_module import load_trainer  # noqa: E402
from unicam import DS, io  # noqa: E402
from unicam.convert import mapping_error  # noqa: E402
from unicam.synthetic import render_sequence, write_euroc  # noqa: E402

TRUTH = DS(70.0, 70.0, 63.5, 47.5, xi=-0.2, alpha=0.57, size=(128, 96))


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    """40 frames of the room through a DS camera that rotates about all axes (the calibrator's
    own doctest sequence), in EuRoC layout with the truth as its calibration.json."""
    root = tmp_path_factory.mktemp("data") / "DS_room"
    write_euroc(render_sequence(TRUTH, frames=40, supersample=2, rotation=0.05), root)
    return str(root)


def test_default_start_is_the_calibrator_and_the_guard_keeps_its_best(sequence, tmp_path):
    """The default path (--init geometry, the guard on): the learned stage starts from the
    calibrator's camera, every epoch's guard error is logged, and the camera written is the
    one of the lowest guard error over the start and every epoch (so it is never rated worse
    than the start); report.json holds the start's and the end's mapping errors."""
    trainer = load_trainer()
    reference = os.path.join(sequence, "mav0", "cam0", "calibration.json")
    argv = [
        "--model", "ds", "--data", sequence, "--reference", reference, "--size", "128x96",
        "--epochs", "3", "--warmup-epochs", "1", "--steps-per-epoch", "3", "--batch-size", "2",
        "--width", "8", "--lr-intrinsics", "5e-2", "--refine-lr-scale", "1", "--quiet",
        "--out", str(tmp_path),
    ]  # fmt: skip
    report = trainer.train(argv)
    name = "DS_room"
    start = report["start"][name]
    assert report["init"] == "geometry" and start["geometry"]["keyframes"] >= 6
    assert start["geometry"]["held_out_tracks"] > 20
    # a turning, translating camera: the calibrator's degeneracy check has nothing to flag
    assert start["geometry"]["reliable"] is True and start["geometry"]["warnings"] == []
    assert start["mapping_error_px"] < 0.3  # the calibrator's camera, not the size guess (17 px)
    with open(tmp_path / "intrinsics.csv") as file:
        rows = list(csv.DictReader(file))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3]
    guard = [start["guard_px"]] + [float(r["guard_px"]) for r in rows]
    assert all(math.isfinite(g) and g > 0 for g in guard)
    # the first epoch is the warm-up: the camera (and so its guard error) has not moved
    assert float(rows[0]["guard_px"]) == pytest.approx(start["guard_px"], rel=1e-6)
    best = min(range(len(guard)), key=guard.__getitem__)
    assert report["guard"][name] == {"kept_epoch": best, "guard_px": guard[best]}
    # the camera written is that epoch's (the start's for epoch 0)
    written = io.load(str(tmp_path / "calibration.json"))
    written = written[0] if isinstance(written, list) else written
    if best == 0:
        expected = list(start["parameters"].values())
    else:
        expected = [float(rows[best - 1][n]) for n in DS.param_names]
    assert written.params.tolist() == pytest.approx(expected, rel=1e-9)
    entry = report["sequences"][name]
    assert entry["mapping_error_px"] == pytest.approx(float(mapping_error(written, TRUTH)), 1e-6)
    # the learned stage moved (a large rate on purpose), and the last epoch's camera is reported
    assert report["final_learned"][name]["parameters"] != start["parameters"]
    with open(tmp_path / "report.json") as file:
        assert json.load(file)["guard"] == report["guard"]


@pytest.fixture(scope="module")
def found(sequence):
    """The trainer's geometric start and guard on the sequence (the default: poses fixed)."""
    trainer = load_trainer()
    from selfcalib.geometry import start_from_geometry

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        frames = trainer.load_sequence(sequence, (128, 96), None)
        return start_from_geometry(frames, DS)
    finally:
        torch.set_num_threads(threads)


def test_the_guard_rates_the_true_camera_best(found):
    """The guard's error is smallest at the truth and grows as the focal length (and with it
    the mapping error) moves away from it, either way: it sees the drift with no reference."""
    assert found.refused is None and found.guard is not None
    assert found.guard.poses == "fixed"
    assert float(mapping_error(found.camera, TRUTH)) < 0.3
    errors = {}
    for factor in (0.9, 0.97, 1.0, 1.03, 1.1):
        params = TRUTH.params.clone()
        params[:2] *= factor
        errors[factor] = found.guard.error(DS.from_params(params, TRUTH.size))[0]
    assert errors[0.9] > errors[0.97] > errors[1.0] < errors[1.03] < errors[1.1]
    assert found.guard.start_error < errors[0.97] and found.guard.start_error < errors[1.03]
    with pytest.raises(TypeError, match="holds a ds camera"):
        from unicam import UCM

        found.guard.error(UCM(70.0, 70.0, 63.5, 47.5, 0.6, size=(128, 96)))


def _changed(**changes) -> DS:
    params = TRUTH.params.clone()
    names = DS.param_names
    for name, factor in changes.pop("scale", {}).items():
        params[names.index(name)] *= factor
    for name, delta in changes.items():
        params[names.index(name)] += delta
    return DS.from_params(params, TRUTH.size)


def test_the_guard_ranks_focal_and_shape_errors_as_the_mapping_error_does(found):
    """Cameras pixels off the truth, some by their focal length, some by their distortion's
    shape: wherever two mapping errors differ by 1.6 times or more, the guard orders the two
    cameras the same way. Held at the calibrator's poses, the held-out tracks see a focal error
    (the rotations between keyframes are the calibrator's); re-solving the poses would absorb
    it, and that guard rated a focal length 20 % off (7.7 px) better than a shape error of
    0.85 px here. Not 1.5: a focal length 20 % short and one 20 % long are rated alike (2.21
    px, the error grows with |f - f_true|) while their mapping errors are 11.5 and 7.7 px, a
    ratio of 1.5 to the fifth digit."""
    cameras = [_changed(scale={"fx": f, "fy": f}) for f in (0.8, 0.9, 1.1, 1.2)] + [
        _changed(xi=dxi, alpha=dalpha)
        for dxi, dalpha in ((0.1, 0), (0, 0.05), (0.2, -0.1), (-0.15, 0.05), (0.3, 0))
    ]
    mapping = [float(mapping_error(camera, TRUTH)) for camera in cameras]
    rated = [found.guard.error(camera)[0] for camera in cameras]
    assert min(mapping) > 0.5 and max(mapping) > 10  # pixels off, as a learned route's are
    misordered = [
        (mapping[i], mapping[j], rated[i], rated[j])
        for i in range(len(cameras))
        for j in range(len(cameras))
        if mapping[j] >= 1.6 * mapping[i] and not rated[j] > rated[i]
    ]
    assert not misordered, misordered


def test_the_guard_checks_its_poses_argument(found):
    from selfcalib.geometry import Guard

    with pytest.raises(ValueError, match="poses must be 'fixed' or 'solved'"):
        Guard(found.guard.base, None, None, poses="free")


def test_pair_poses_chain_and_mirror():
    """Per-frame pose parameters: the pose from target t to t + gap is the inverse of the pose
    from target t + gap back to t, and a flipped sample gets the mirrored pose M T M."""
    trainer = load_trainer()
    torch.manual_seed(0)
    poses = trainer.networks.PairPoses(12, gap=2)
    with torch.no_grad():
        poses.motion.normal_(0, 0.1)
    targets = torch.tensor([2, 5, 7])
    no_flip = torch.zeros(3, dtype=torch.bool)
    _, forward = poses(targets, no_flip)
    backward, _ = poses(targets + 2, no_flip)
    eye = torch.eye(4).expand(3, 4, 4)
    assert torch.allclose(backward @ forward, eye, atol=1e-5)
    M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0]))
    flipped = poses(targets, torch.tensor([True, False, True]))
    plain = poses(targets, no_flip)
    for a, b in zip(flipped, plain, strict=True):
        assert torch.allclose(a[[0, 2]], M @ b[[0, 2]] @ M) and torch.equal(a[1], b[1])


def test_a_start_the_calibrator_flags_is_kept_and_said(tmp_path, capsys):
    """A camera that only turns: the calibrator's result is flagged as unreliable; the trainer
    still starts from it (closer than the size guess in every flagged case measured) and says
    so on stderr and in report.json."""
    trainer = load_trainer()
    root = tmp_path / "turning"
    write_euroc(
        render_sequence(TRUTH, frames=40, supersample=2, rotation=0.05, translation=0), root
    )
    argv = [
        "--model", "ds", "--data", str(root), "--size", "128x96", "--epochs", "1",
        "--warmup-epochs", "1", "--steps-per-epoch", "1", "--batch-size", "2", "--width", "8",
        "--quiet", "--out", str(tmp_path / "out"),
    ]  # fmt: skip
    report = trainer.train(argv)
    geometry = report["start"]["turning"]["geometry"]
    assert geometry["reliable"] is False and geometry["warnings"], geometry
    # the start is the calibrator's camera, not the size guess
    assert report["start"]["turning"]["parameters"]["fx"] != pytest.approx((128 + 96) / 2)
    captured = capsys.readouterr()
    assert "flagged as unreliable" in captured.err
    assert geometry["warnings"][0] in captured.err
