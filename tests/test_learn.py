"""Learnable cameras: bounded reparameterisation, steps, freezing, per-sequence sets, and the
recovery of a perturbed camera through the photometric loss with the true depth and pose."""

import math
import os

import pytest
import torch
import torch.nn.functional as F

from unicam import DS, EUCM, UCM, Pinhole, RadTan
from unicam.convert import mapping_error
from unicam.learn import CameraSet, LearnableCamera
from unicam.synthetic import reference_camera, render_sequence
from unicam.warp import synthesize

MODELS = [Pinhole, UCM, EUCM, DS]
SIZE = (384, 256)


@pytest.mark.parametrize("model", MODELS)
def test_from_size(model):
    camera = LearnableCamera.from_size(model, SIZE)()
    assert type(camera) is model and camera.size == SIZE
    expected = [320.0, 320.0, 191.5, 127.5, *model.default_extra()]
    assert torch.allclose(camera.params, torch.tensor(expected))


@pytest.mark.parametrize(
    "camera",
    [
        Pinhole(458.654, 457.296, 367.215, 248.375, size=(752, 480)),
        UCM(235.4, 245.1, 186.5, 132.6, alpha=0.95, size=SIZE),
        EUCM(460.76, 459.41, 365.89, 249.33, alpha=0.59, beta=1.13, size=(752, 480)),
        DS(181.4, 188.9, 186.4, 132.6, xi=-0.9, alpha=0.05, size=SIZE),
    ],
    ids=lambda c: c.name,
)
def test_round_trip_from_a_prior(camera):
    learnable = LearnableCamera.from_camera(camera)
    assert learnable().allclose(camera.to(torch.float32), rtol=1e-6, atol=1e-6)
    assert learnable.camera().allclose(camera.to(torch.float64), rtol=1e-6, atol=1e-6)
    # A resize on the way in and on the way out.
    small = LearnableCamera.from_camera(camera, (192, 128))
    assert small().size == (192, 128)
    assert small.camera(camera.size).allclose(camera.to(torch.float64), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("model", MODELS)
def test_any_raw_value_is_inside_the_bounds(model):
    learnable = LearnableCamera.from_size(model, SIZE)
    for value in (-1e4, -30.0, 0.0, 30.0, 1e4):
        with torch.no_grad():
            learnable.raw.fill_(value)
        params = learnable.values()
        model.from_params(params.double(), SIZE)  # checks every bound
        assert torch.isfinite(params).all()
    with torch.no_grad():
        learnable.raw.normal_(0, 300)
    values = learnable.values()
    for name in model.param_names:
        assert not model.bound(name).outside(values[model.param_names.index(name)]).any()


def test_open_bounds():
    learnable = LearnableCamera.from_size(DS, SIZE)
    with torch.no_grad():
        learnable.raw.copy_(torch.tensor([-5.0, -5.0, 0.0, 0.0, 500.0, -500.0]))
    fx, fy, _, _, xi, alpha = learnable.values().tolist()
    assert fx > 0 and fy > 0 and -1 < xi < 1 and 0 < alpha < 1
    with torch.no_grad():
        learnable.raw.fill_(1e3)
    assert learnable.values()[5] < 1  # sigmoid saturates, never reaches 1 in float64 terms


def test_steps_per_parameter():
    learnable = LearnableCamera.from_size(EUCM, SIZE, scale=2.0, steps={"cy": 5.0})
    rows = []
    for index in range(6):
        learnable.raw.grad = None
        learnable.values()[index].backward()
        rows.append(learnable.raw.grad.clone())
    jacobian = torch.stack(rows)
    # At the start one raw unit moves pixels by `scale`, alpha and beta by scale / 100.
    expected = torch.tensor([2.0, 2.0, 2.0, 5.0, 0.02, 0.02])
    assert torch.allclose(jacobian, torch.diag(expected))
    with pytest.raises(ValueError, match="unknown parameters"):
        LearnableCamera.from_size(EUCM, SIZE, steps={"xi": 1.0})


def test_init_checks():
    with pytest.raises(ValueError, match="alpha"):
        LearnableCamera(UCM, SIZE, [300.0, 300.0, 191.5, 127.5, 1.5])
    with pytest.raises(ValueError, match="shape"):
        LearnableCamera(UCM, SIZE, [300.0, 300.0, 191.5, 127.5])
    with pytest.raises(ValueError, match="single camera"):
        LearnableCamera.from_camera(UCM(torch.tensor([1.0, 2.0]), 1.0, 0.0, 0.0, 0.5))


def test_freeze_and_unfreeze():
    learnable = LearnableCamera.from_size(UCM, SIZE)
    optimiser = torch.optim.Adam(learnable.parameters(), lr=0.1)
    learnable.freeze()
    assert learnable.frozen
    before = learnable.values().detach().clone()
    loss = learnable().params.sum()
    assert not loss.requires_grad
    optimiser.step()
    assert torch.equal(learnable.values(), before)
    learnable.unfreeze()
    learnable().params.sum().backward()
    optimiser.step()
    assert not torch.equal(learnable.values().detach(), before)


def test_state_dict_restores_the_camera():
    prior = UCM(235.4, 245.1, 186.5, 132.6, alpha=0.65, size=SIZE)
    a = LearnableCamera.from_camera(prior)
    with torch.no_grad():
        a.raw.normal_()
    b = LearnableCamera.from_size(UCM, SIZE)
    b.load_state_dict(a.state_dict())
    assert torch.equal(a.values(), b.values())


def test_camera_set_batches_sequences_and_flips():
    cams = CameraSet(
        {
            "MH_01": LearnableCamera.from_camera(UCM(200.0, 210.0, 180.0, 130.0, 0.6, size=SIZE)),
            "V1_01": LearnableCamera.from_camera(UCM(220.0, 230.0, 195.0, 125.0, 0.5, size=SIZE)),
        }
    )
    assert len(cams) == 2 and "MH_01" in cams and list(cams) == ["MH_01", "V1_01"]
    batch = cams.batch(["V1_01", "MH_01", "V1_01"], flip=torch.tensor([False, False, True]))
    assert batch.batch_shape == (3,)
    assert torch.allclose(batch.fx, torch.tensor([220.0, 200.0, 220.0]))
    assert torch.allclose(batch.cx, torch.tensor([195.0, 180.0, 383 - 195.0]))
    # The flipped camera is the camera of the flipped image.
    assert batch[2].allclose(cams["V1_01"]().flip(), rtol=1e-6)
    batch.params.sum().backward()
    assert cams["V1_01"].raw.grad[2] == 0  # cx and its flip cancel
    assert cams["MH_01"].raw.grad[2] > 0
    parameters = list(cams.parameters())
    assert len(parameters) == 2


def test_camera_set_flips_parameters_odd_in_x():
    # RadTan's p2 multiplies x: the mirrored image's camera has -p2, not only a new cx.
    camera = RadTan(300.0, 310.0, 190.0, 130.0, -0.28, 0.07, 2e-4, 1.7e-5, size=SIZE)
    cams = CameraSet({"cam0": LearnableCamera.from_camera(camera)})
    batch = cams.batch(["cam0", "cam0"], flip=torch.tensor([False, True]))
    assert batch[1].allclose(camera.flip().to(torch.float32), rtol=1e-5, atol=1e-9)
    assert batch[1].params[7] == -batch[0].params[7] and batch[1].params[6] == batch[0].params[6]
    # The flipped camera maps the mirrored scene to the mirrored image.
    points = torch.tensor([[0.3, -0.2, 1.0], [-0.5, 0.4, 1.0]])
    pixels, _ = batch[0].project(points)
    mirrored, _ = batch[1].project(points * torch.tensor([-1.0, 1.0, 1.0]))
    assert torch.allclose(mirrored[:, 0], SIZE[0] - 1 - pixels[:, 0], atol=1e-4)
    assert torch.allclose(mirrored[:, 1], pixels[:, 1], atol=1e-4)


# ---------------------------------------------------------------------------------------------
# recovery through the photometric loss, true depth and pose (design.md's recipe)


def _box(images):
    return F.avg_pool2d(images, 3, 1, 1, count_include_pad=False)


def recover(model, size, frames, steps, seed=0):
    """Perturb the true camera (10 % focal and principal point, alpha + 0.1) and optimise the
    intrinsics alone through an L1 photometric loss on lightly blurred supersampled frames."""
    truth = reference_camera(model, size).to(torch.float32)
    seq = render_sequence(truth, frames=frames, seed=seed, supersample=4)
    params = truth.params.double().clone()
    params[:4] *= torch.tensor([1.1, 0.9, 1.1, 0.9], dtype=torch.float64)
    params[truth.param_names.index("alpha")] += 0.1
    start = type(truth).from_params(params, truth.size)
    learnable = LearnableCamera.from_camera(start, scale=1.0)  # raw units: pixels, 0.01
    optimiser = torch.optim.Adam(learnable.parameters(), lr=1.0)
    schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda i: 0.01 ** (i / steps))
    pairs = [(t, s) for t in range(frames) for s in (t - 1, t + 1) if 0 <= s < frames]
    targets = torch.tensor([t for t, _ in pairs])
    sources = torch.tensor([s for _, s in pairs])
    T = torch.stack([seq.relative_pose(s, t) for t, s in pairs]).float()
    images = _box(seq.images)
    depth, valid_target = seq.depth[targets], seq.valid[targets]
    for _ in range(steps):
        camera = learnable()
        warped, valid = synthesize(images[sources], depth, T, camera, camera, kind="range")
        valid = valid & valid_target
        loss = ((warped - images[targets]).abs() * valid).sum() / valid.sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
    return float(mapping_error(start, truth)), float(mapping_error(learnable.camera(), truth))


# Measured (mutation/thresholds.py; 1 and 2 threads, ATEN_CPU_CAPABILITY default, avx2 and
# this machine's avx512, which agree to 1e-5 relative): after 70 steps UCM 0.0749 px, EUCM
# 0.0573 px, DS 0.0968 px, the last 3 % under the 0.1 px bound; DS gets 100 steps (0.028 px).
RECOVERY_STEPS = {"ucm": 70, "eucm": 70, "ds": 100}


@pytest.mark.parametrize("model", ["ucm", "eucm", "ds"])
def test_intrinsics_alone_recover_the_camera(model):
    before, after = recover(model, (96, 64), frames=10, steps=RECOVERY_STEPS[model])
    assert before > 2.5
    assert after < 0.1, (model, after)


@pytest.mark.skipif(not os.environ.get("UNICAM_SLOW"), reason="slow; set UNICAM_SLOW=1")
@pytest.mark.parametrize("model", ["ucm", "eucm", "ds"])
def test_intrinsics_alone_recover_the_camera_at_192x128(model):
    before, after = recover(model, (192, 128), frames=6, steps=150)
    assert before > 5
    assert after < 0.1, (model, after)


def test_recover_reports_mapping_errors():
    assert math.isfinite(recover("ds", (48, 32), frames=3, steps=2)[1])


# ------------------------------------------------------------------------------------------------
# parameter groups


@pytest.mark.parametrize("model", [DS, EUCM])
def test_frozen_groups_keep_their_values_and_resume_from_them(model):
    """A calibration's staging: focal alone, then the principal point, then the shape. Held
    parameters do not move under Adam (whose momentum would move a zero-gradient entry), the
    others do, and a released one goes on from the value it was held at."""
    torch.manual_seed(0)
    learnable = LearnableCamera.from_size(model, (96, 64)).freeze("principal_point", "shape")
    optimiser = torch.optim.Adam(learnable.parameters(), lr=0.05)
    points = torch.randn(50, 3) + torch.tensor([0.0, 0.0, 3.0])
    target = model.from_params(learnable.values().detach() * 1.05).project(points)[0]

    def steps(count):
        for _ in range(count):
            optimiser.zero_grad()
            pixels, valid = learnable().project(points)
            ((pixels - target)[valid] ** 2).mean().backward()
            optimiser.step()

    start = learnable.values().detach().clone()
    steps(5)
    moved = learnable.values().detach()
    held = [learnable.param_names.index(n) for n in learnable.frozen_names]
    assert learnable.frozen_names == ("cx", "cy", *model.param_names[4:])
    torch.testing.assert_close(moved[held], start[held], rtol=0, atol=0)
    assert (moved[:2] != start[:2]).all(), "the focal length is learned"
    learnable.unfreeze("principal_point")
    torch.testing.assert_close(learnable.values().detach(), moved, rtol=0, atol=0)
    steps(5)
    again = learnable.values().detach()
    assert (again[2:4] != moved[2:4]).all()
    torch.testing.assert_close(again[4:], start[4:], rtol=0, atol=0)
    learnable.unfreeze()
    assert learnable.frozen_names == ()


def test_freeze_names_an_unknown_group():
    learnable = LearnableCamera.from_size(UCM, (96, 64))
    with pytest.raises(ValueError, match="unknown parameter group 'distortion'"):
        learnable.freeze("distortion")
    assert learnable.freeze("alpha").frozen_names == ("alpha",)
    assert learnable.freeze().frozen and learnable.frozen_names == UCM.param_names


def test_functional_layer_is_the_camera_methods():
    from unicam import functional

    g = torch.Generator().manual_seed(1)
    params = torch.tensor([[300.0, 310.0, 320.0, 240.0, -0.2, 0.6]]).repeat(3, 1)
    points = torch.randn(3, 40, 3, generator=g)
    pixels, valid = functional.project("ds", params, points)
    expected = DS.from_params(params).project(points)
    torch.testing.assert_close(pixels, expected[0], rtol=0, atol=0)
    assert torch.equal(valid, expected[1])
    rays, ok = functional.unproject(DS, params, pixels)
    both = valid & ok
    assert both.float().mean() > 0.5
    torch.testing.assert_close(rays[both], (points / points.norm(dim=-1, keepdim=True))[both])
    with pytest.raises(ValueError, match="DS parameter alpha must be in"):
        functional.project("ds", torch.tensor([300.0, 300.0, 320.0, 240.0, 0.0, 1.5]), points)
    assert functional.param_groups("pinhole")["shape"] == ()
