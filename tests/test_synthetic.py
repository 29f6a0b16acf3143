"""The synthetic room: determinism, shapes, depth against geometry, motion, the EuRoC writer."""

import csv
import math
import os

import numpy as np
import pytest
import torch

from unicam import UCM, Pinhole, io
from unicam.synthetic import (
    Room,
    reference_camera,
    render,
    render_sequence,
    trajectory,
    write_euroc,
    write_png,
)

SIZE = (48, 32)


@pytest.mark.parametrize("model", ["pinhole", "ucm", "eucm", "ds"])
def test_same_seed_same_sequence(model):
    camera = reference_camera(model, SIZE)
    a = render_sequence(camera, frames=3, seed=3, supersample=2)
    b = render_sequence(camera, frames=3, seed=3, supersample=2)
    for name in ("images", "depth", "valid", "poses"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    assert a.timestamps == b.timestamps
    c = render_sequence(camera, frames=3, seed=4, supersample=2)
    assert not torch.equal(a.images, c.images)


def test_shapes_dtypes_and_any_size():
    camera = reference_camera("ds", (752, 480))
    seq = render_sequence(camera, frames=2, seed=0, size=(37, 23), supersample=1)
    assert seq.camera.size == (37, 23)
    assert seq.images.shape == (2, 1, 23, 37) and seq.images.dtype == torch.float32
    assert seq.depth.shape == (2, 1, 23, 37) and seq.valid.dtype == torch.bool
    assert seq.poses.shape == (2, 4, 4) and seq.poses.dtype == torch.float64
    assert 0 <= seq.images.min() and seq.images.max() <= 1
    assert seq.images.std() > 0.05  # textured, not flat
    assert len(seq.timestamps) == 2 and seq.timestamps[1] - seq.timestamps[0] == 50_000_000


def test_validity_mask_of_a_fisheye_circle():
    # alpha 0.8 with a short focal: the image corners lie outside the unprojection domain.
    camera = UCM(12.0, 12.0, 23.5, 15.5, alpha=0.8, size=SIZE)
    images, depth, valid = render(camera, torch.eye(4, dtype=torch.float64), supersample=2)
    assert valid.shape == (1, 32, 48)
    assert not valid[0, 0, 0] and valid[0, 16, 24]
    assert (images[~valid] == 0).all() and (depth[~valid] == 0).all()
    assert (depth[valid] > 0).all()


def test_depth_is_the_range_to_the_walls():
    room = Room.generate(0, boxes=0, half=(4.0, 2.5, 3.0))
    camera = Pinhole(20.0, 20.0, 23.5, 15.5, size=SIZE)
    pose = torch.eye(4, dtype=torch.float64)
    pose[:3, 3] = torch.tensor([0.5, -0.2, 1.0], dtype=torch.float64)
    _, depth, valid = render(camera, pose, room, supersample=1)
    assert valid.all()
    rays, _ = camera.unproject(torch.tensor([[23.0, 15.0], [0.0, 15.0]]))
    # Both rays meet the wall z = 3 (the field of view is narrow enough).
    expected = (3.0 - 1.0) / rays[:, 2]
    assert torch.allclose(depth[0, 15, 23], expected[0], rtol=1e-5)
    assert torch.allclose(depth[0, 15, 0], expected[1], rtol=1e-5)


def test_boxes_stand_clear_of_the_centre():
    room = Room.generate(5, boxes=6)
    low, high = room.boxes_low, room.boxes_high
    nearest = torch.maximum(torch.minimum(torch.zeros(3, dtype=low.dtype), high), low)
    assert (nearest.norm(dim=-1) > 1.4).all()
    assert (low >= -room.half).all() and (high <= room.half).all()


def test_trajectory_is_smooth_and_turns_about_all_three_axes():
    poses = trajectory(60, seed=2)
    R = poses[:, :3, :3]
    eye = torch.eye(3, dtype=torch.float64)
    assert torch.allclose(R @ R.transpose(-1, -2), eye.expand_as(R), atol=1e-12)
    relative = R[:-1].transpose(-1, -2) @ R[1:]
    angle = torch.arccos(((relative.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1))
    assert angle.max() < 0.06 and angle.min() > 0.005  # smooth, never still
    steps = (poses[1:, :3, 3] - poses[:-1, :3, 3]).norm(dim=-1)
    assert steps.max() < 0.05 and (poses[:, :3, 3].norm(dim=-1) < 1.2).all()
    # The angular velocity in the camera frame has a real component about every axis.
    omega = (
        torch.stack(
            (
                relative[:, 2, 1] - relative[:, 1, 2],
                relative[:, 0, 2] - relative[:, 2, 0],
                relative[:, 1, 0] - relative[:, 0, 1],
            ),
            -1,
        )
        / 2
    )
    assert (omega.abs().mean(0) > 0.003).all()


def test_png_writer(tmp_path):
    cv2 = pytest.importorskip("cv2")
    image = torch.linspace(0, 1, 7 * 5).reshape(5, 7)
    path = tmp_path / "image.png"
    write_png(path, image)
    back = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert back.shape == (5, 7) and back.dtype == np.uint8
    assert np.array_equal(back, (image * 255).round().to(torch.uint8).numpy())


def test_euroc_layout_reads_back(tmp_path):
    cv2 = pytest.importorskip("cv2")
    camera = reference_camera("eucm", SIZE)
    seq = render_sequence(camera, frames=3, seed=1, supersample=2)
    root = write_euroc(seq, tmp_path / "MH_synthetic")
    folder = os.path.join(root, "mav0", "cam0")
    with open(os.path.join(folder, "data.csv")) as file:
        rows = list(csv.reader(file))
    assert rows[0][0].startswith("#timestamp")
    assert [int(r[0]) for r in rows[1:]] == seq.timestamps
    for index, (stamp, name) in enumerate(rows[1:]):
        assert name == f"{stamp}.png"
        image = cv2.imread(os.path.join(folder, "data", name), cv2.IMREAD_UNCHANGED)
        assert image.shape == (32, 48)
        assert np.abs(image / 255.0 - seq.images[index, 0].numpy()).max() <= 0.5 / 255 + 1e-6
    back = io.load(os.path.join(folder, "calibration.json"))
    assert back.allclose(camera, rtol=1e-12)
    with open(os.path.join(folder, "T_world_cam.csv")) as file:
        poses = list(csv.reader(file))[1:]
    values = torch.tensor([[float(v) for v in row[1:]] for row in poses], dtype=torch.float64)
    assert torch.equal(values.reshape(3, 3, 4), seq.poses[:, :3])


def test_reference_cameras():
    for model in ("pinhole", "ucm", "eucm", "ds"):
        camera = reference_camera(model, (384, 256))
        assert camera.name == model and camera.size == (384, 256)
    assert math.isclose(reference_camera("ucm", (384, 256)).fx.item(), 235.4, rel_tol=1e-12)
    with pytest.raises(ValueError, match="unknown camera model 'fisheye624'"):
        reference_camera("fisheye624")
    with pytest.raises(ValueError, match="no reference camera for 'kb4'"):
        reference_camera("kb4")
