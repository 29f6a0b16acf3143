"""Smoke test of the reference trainer on a tiny synthetic sequence written in EuRoC layout."""

import json
import math
import os
import subprocess
import sys

import pytest
import torch

pytest.importorskip("kornia")
pytest.importorskip("PIL")

from trainer_module import load_trainer  # noqa: E402
from unicam import io  # noqa: E402
from unicam.synthetic import reference_camera, render_sequence, write_euroc  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def one_thread():
    """The trainer on one thread: on 2 cores shared with other work, two OpenMP threads wait on
    each other (measured under a load of 12: 170 s for a 6-step run that takes 8 s on one)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "MH_synthetic"
    seq = render_sequence(reference_camera("ucm", (64, 48)), frames=10, seed=0, supersample=2)
    write_euroc(seq, root)
    return str(root)


def _run(trainer, sequence, out, epochs, *extra):
    calibration = os.path.join(sequence, "mav0", "cam0", "calibration.json")
    argv = [
        "--model", "ucm", "--data", sequence, "--size", "64x48", "--epochs", str(epochs),
        "--steps-per-epoch", "8", "--batch-size", "2", "--width", "8", "--out", str(out),
        "--reference", calibration, "--init-alpha", "0.95", "--lr", "1e-3", "--quiet", "--init", "size", *extra,
    ]  # fmt: skip
    return trainer.train(argv)


def test_loss_falls_nothing_nan_and_resume_is_exact(sequence, tmp_path):
    trainer = load_trainer()
    straight = _run(trainer, sequence, tmp_path / "a", 3, "--lr-step", "2")
    assert straight["status"] == "finished" and straight["steps"] == 24
    entry = straight["sequences"]["MH_synthetic"]
    assert all(math.isfinite(v) for v in entry["parameters"].values())
    assert math.isfinite(entry["mapping_error_px"]) and math.isfinite(straight["final_loss"])
    with open(tmp_path / "a" / "intrinsics.csv") as file:
        rows = file.read().splitlines()
    assert len(rows) == 4 and rows[0].startswith("epoch,sequence,loss,fx")
    losses = [float(row.split(",")[2]) for row in rows[1:]]
    assert losses[-1] < losses[0], losses
    assert os.path.isfile(tmp_path / "a" / "intrinsics.png")
    learned = io.load(tmp_path / "a" / "calibration.json")
    assert learned.name == "ucm" and learned.size == (64, 48)
    basalt, metadata = io.load(tmp_path / "a" / "calibration_basalt.json", with_metadata=True)
    assert metadata.format == "basalt" and basalt.allclose(learned, rtol=0, atol=0)
    with open(tmp_path / "a" / "report.json") as file:
        assert json.load(file)["sequences"]["MH_synthetic"]["parameters"]["alpha"] < 0.96

    # Stopped after one epoch and resumed: with StepLR(step 2) the learning rate halves
    # between epochs 2 and 3, which the resumed run only knows from the scheduler's state.
    _run(trainer, sequence, tmp_path / "b", 1, "--lr-step", "2")
    resumed = _run(trainer, sequence, tmp_path / "b", 3, "--resume", "--lr-step", "2")
    assert resumed["steps"] == 24
    # The learned parameters are bit for bit the same; the mapping error computed from them
    # may differ in the last bit (CPU reductions can depend on memory alignment).
    a_entry, b_entry = straight["sequences"]["MH_synthetic"], resumed["sequences"]["MH_synthetic"]
    assert b_entry["parameters"] == a_entry["parameters"]
    assert b_entry["parameter_errors"] == a_entry["parameter_errors"]
    assert b_entry["mapping_error_px"] == pytest.approx(a_entry["mapping_error_px"], rel=1e-12)
    a = torch.load(tmp_path / "a" / "checkpoint.pt", weights_only=False)
    b = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    for key in a["depth_net"]:
        assert torch.equal(a["depth_net"][key], b["depth_net"][key]), key
    assert torch.equal(
        a["cameras"]["cameras.MH_synthetic.raw"], b["cameras"]["cameras.MH_synthetic.raw"]
    )
    assert a["scheduler"] == b["scheduler"] and a["scheduler"]["last_epoch"] == 3
    lrs = [group["lr"] for group in a["optimiser"]["param_groups"]]
    # --lr 1e-3 and --lr-intrinsics 1e-3, each halved once (after epoch 2)
    assert lrs == [group["lr"] for group in b["optimiser"]["param_groups"]] == [5e-4, 5e-4]


def test_non_finite_loss_stops_and_keeps_the_checkpoint(sequence, tmp_path, monkeypatch):
    trainer = load_trainer()
    calls = {"n": 0}
    real = trainer.compute_loss

    def poisoned(*args):
        calls["n"] += 1
        loss = real(*args)
        return loss * math.nan if calls["n"] == 11 else loss

    monkeypatch.setattr(trainer.loop, "compute_loss", poisoned)  # where the loop looks it up
    with pytest.raises(SystemExit, match="non-finite loss"):
        _run(trainer, sequence, tmp_path, 3)
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert state["epoch"] == 1 and state["step"] == 8
    assert all(torch.isfinite(v).all() for v in state["depth_net"].values())
    with open(tmp_path / "report.json") as file:
        assert json.load(file)["status"].startswith("stopped: non-finite loss")
    assert not os.path.exists(tmp_path / "calibration.json")


def test_flipped_batches_flip_the_intrinsics():
    trainer = load_trainer()
    from unicam import UCM
    from unicam.learn import CameraSet, LearnableCamera

    cams = CameraSet(
        {"s": LearnableCamera.from_camera(UCM(50.0, 50.0, 30.0, 20.0, 0.6, size=(64, 48)))}
    )
    batch = cams.batch(["s", "s"], flip=torch.tensor([False, True]))
    assert batch.cx.tolist() == [30.0, 33.0]
    assert trainer.parse_size("384x256") == (384, 256)


@pytest.mark.parametrize("old_guess", [False, True])
def test_size_guess_has_square_pixels_in_the_original_frames(old_guess):
    """752 x 480 frames trained at 128 x 96: fx = fy = (752 + 480) / 2 at 752 x 480, resized,
    so fy / fx is the resize's change of aspect; --square-at-training-size guesses at 128 x 96."""
    trainer = load_trainer()
    extra = ["--square-at-training-size"] if old_guess else []
    args = trainer.arguments(["--model", "ds", "--size", "128x96", *extra])
    frames = torch.zeros(2, 3, 96, 128)
    camera = trainer.build_cameras(args, [trainer.Sequence("a", frames, (752, 480))])["a"].camera()
    fx, fy, cx, cy = camera.params[:4].tolist()
    if old_guess:
        assert fx == pytest.approx(112.0) and fy == pytest.approx(112.0)
    else:
        assert fx == pytest.approx(616.0 * 128 / 752) and fy == pytest.approx(616.0 * 96 / 480)
    assert (cx, cy) == pytest.approx((63.5, 47.5))


def test_oracle_depth_and_pose_recover_the_camera(tmp_path):
    """With the true depth and poses in place of the networks, the trainer's loss, warp, flips
    and camera batching take the size-based guess (12 px off) to the true DS camera. Poses left
    unmirrored on flipped samples end 4-5 px off; the networks' own runs 3-7 px (tutorial)."""
    trainer = load_trainer()
    argv = [
        "--preset", "cpu", "--model", "ds", "--oracle", "depth", "--oracle", "pose",
        "--size", "96x64", "--frames", "30", "--epochs", "1", "--steps-per-epoch", "150",
        "--batch-size", "2", "--quiet", "--init", "size", "--out", str(tmp_path),
    ]  # fmt: skip
    report = trainer.train(argv)
    assert report["sequences"]["synthetic"]["mapping_error_px"] < 0.5


def test_oracle_needs_the_synthetic_ground_truth(sequence, tmp_path):
    trainer = load_trainer()
    with pytest.raises(SystemExit, match="--oracle needs the ground truth"):
        _run(trainer, sequence, tmp_path, 1, "--oracle", "pose")


# ---------------------------------------------------------------------------------------------
# several processes (torchrun, gloo on the CPU)


@pytest.fixture(scope="module")
def second_sequence(tmp_path_factory):
    """Another camera (UCM, another focal length, principal point and alpha) and motion."""
    from unicam import UCM

    root = tmp_path_factory.mktemp("data") / "V1_synthetic"
    camera = UCM(44.0, 45.0, 32.5, 24.0, 0.55, size=(64, 48))
    write_euroc(render_sequence(camera, frames=10, seed=1, supersample=2), root)
    return str(root)


def _two_sequences(sequence, second_sequence, out, epochs, *extra):
    references = [os.path.join(s, "mav0", "cam0", "calibration.json") for s in (sequence, second_sequence)]  # fmt: skip
    return [
        "--model", "ucm", "--data", sequence, "--data", second_sequence,
        "--reference", references[0], "--reference", references[1], "--size", "64x48",
        "--epochs", str(epochs), "--steps-per-epoch", "3", "--batch-size", "4", "--width", "8",
        "--lr", "1e-3", "--lr-intrinsics", "2e-2", "--out", str(out), "--quiet", "--init", "size",
        *extra,
    ]  # fmt: skip


def _torchrun(nproc: int, argv: list[str], cwd) -> None:
    # One thread a process: two processes share the two cores of the development machine.
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONHASHSEED="0", MPLBACKEND="Agg")
    command = [
        sys.executable, "-m", "torch.distributed.run", "--standalone",
        "--nproc_per_node", str(nproc), os.path.join(ROOT, "examples", "selfcalib_euroc.py"),
        *argv,
    ]  # fmt: skip
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]


def _assert_same_history(a: list[dict], b: list[dict]) -> None:
    """Two runs that saw the same global batches: per epoch and sequence the same loss, learned
    parameters and mapping error up to float rounding (sums in another order). Measured: batch
    norm over each process's share instead of the global batch moves the loss by 1 % and
    the camera by 0.2 px."""
    assert [(r["epoch"], r["sequence"]) for r in a] == [(r["epoch"], r["sequence"]) for r in b]
    for x, y in zip(a, b, strict=True):
        assert y["loss"] == pytest.approx(x["loss"], rel=1e-4)
        for name in ("fx", "fy", "cx", "cy", "alpha"):
            assert y[name] == pytest.approx(x[name], rel=1e-4, abs=1e-4), (x["epoch"], name)
        assert y["mapping_error_px"] == pytest.approx(x["mapping_error_px"], abs=1e-3)


def test_two_processes_train_as_one_and_resume_on_one(sequence, second_sequence, tmp_path):
    """torchrun with 2 processes (batch 2 each) against 1 process with the same global batch of
    4, on two sequences with a camera each; then the 2-process checkpoint resumed on 1."""
    trainer = load_trainer()
    one, two = tmp_path / "one", tmp_path / "two"
    trainer.train(_two_sequences(sequence, second_sequence, one, 2))
    _torchrun(2, _two_sequences(sequence, second_sequence, two, 1), tmp_path)

    state = torch.load(two / "checkpoint.pt", weights_only=False)
    with open(two / "report.json") as file:
        report = json.load(file)
    assert report["world_size"] == 2 and report["backend"] == "gloo"
    assert (report["global_batch"], report["per_rank_batch"]) == (4, 2)
    # Every process ended with bit for bit the same networks, cameras and optimiser state.
    assert len(report["state_digests"]) == 2 and len(set(report["state_digests"])) == 1
    assert state["world_size"] == 2 and state["step"] == 3
    reference = torch.load(one / "checkpoint.pt", weights_only=False)
    _assert_same_history(reference["history"][:2], state["history"])
    # One camera per sequence, each scored against its own reference.
    entries = report["sequences"]
    assert set(entries) == {"MH_synthetic", "V1_synthetic"}
    assert entries["MH_synthetic"]["reference"]["fx"] != entries["V1_synthetic"]["reference"]["fx"]
    assert entries["MH_synthetic"]["parameters"] != entries["V1_synthetic"]["parameters"]

    # The 2-process checkpoint continued on 1 process: as if one process had run throughout.
    resumed = trainer.train(_two_sequences(sequence, second_sequence, two, 2, "--resume"))
    assert resumed["world_size"] == 1 and resumed["steps"] == 6
    state = torch.load(two / "checkpoint.pt", weights_only=False)
    _assert_same_history(reference["history"], state["history"])
    for net in ("depth_net", "pose_net"):
        for key, value in reference[net].items():
            if value.is_floating_point():
                assert torch.allclose(value, state[net][key], rtol=1e-3, atol=2e-3), (net, key)


def test_global_batches_do_not_depend_on_the_number_of_processes():
    """Each process's share of a step is its slice of the global batch (samples, flips and
    jitter alike): the shares are disjoint and together are what one process draws."""
    trainer = load_trainer()
    samples = [(0, t) for t in range(1, 9)] + [(1, t) for t in range(1, 5)]  # 8 and 4 targets
    for weighting in ("frames", "even"):
        one = trainer.data.GlobalBatches(samples, 4, seed=3, weighting=weighting)
        shares = [
            trainer.data.GlobalBatches(samples, 4, 3, weighting=weighting, rank=r, world_size=2)
            for r in range(2)
        ]
        for sampler in (one, *shares):
            sampler.set_epoch(5)
        epoch = []
        for step in range(len(one) // 4):
            chosen, flip, jitter = one.batch(step)
            parts = [s.batch(step) for s in shares]
            assert [x for p in parts for x in p[0]] == chosen
            assert torch.equal(torch.cat([p[1] for p in parts]), flip)
            assert torch.equal(torch.cat([p[2] for p in parts]), jitter)
            epoch += chosen
        if weighting == "frames":  # every sample once an epoch
            assert sorted(epoch) == sorted(samples)
        else:  # each sequence as often as the longest has frames, the short one repeated
            assert len(one) == 16 and sorted({s for s, _ in epoch}) == [0, 1]
            assert sum(s == 1 for s, _ in epoch) == sum(s == 0 for s, _ in epoch) == 8
            assert set(epoch) == set(samples)
    with pytest.raises(SystemExit, match="multiple of the number of processes"):
        trainer.data.GlobalBatches(samples, 3, 0, world_size=2)


def test_reference_once_or_once_per_sequence(sequence, second_sequence, tmp_path):
    trainer = load_trainer()
    calibration = os.path.join(sequence, "mav0", "cam0", "calibration.json")
    args = trainer.arguments(
        ["--data", sequence, "--data", second_sequence, "--size", "64x48"]
        + ["--reference", calibration] * 3
    )
    with pytest.raises(SystemExit, match="once per --data"):
        trainer.build_sequences(args)


def test_bf16_runs_the_networks_in_bfloat16_and_the_geometry_in_float32(monkeypatch):
    trainer = load_trainer()
    from unicam import UCM

    torch.manual_seed(0)
    depth_net, pose_net = trainer.DepthNet(8), trainer.PoseNet(8)
    seen = {}
    encoder_conv = depth_net.encoder[0][0][1]
    encoder_conv.register_forward_hook(lambda m, i, o: seen.update(conv=o.dtype))  # -> None
    real = trainer.loss.synthesize

    def spy(image, ranges, T, source, target, **options):
        seen.setdefault("warp", set()).update((ranges.dtype, T.dtype, source.params.dtype))
        return real(image, ranges, T, source, target, **options)

    monkeypatch.setattr(trainer.loss, "synthesize", spy)
    camera = UCM(50.0, 49.0, 31.5, 23.5, 0.6, size=(64, 48)).to(torch.float32)
    frames = torch.rand(2, 3, 3, 48, 64)
    networks = trainer.loop.Networks(depth_net, pose_net, trainer.distributed.World(), bf16=True)
    loss = networks(camera, frames, frames, 1e-3, None, None, torch.randn(2, 2, 48, 64))
    loss.backward()
    assert seen["conv"] == torch.bfloat16
    assert seen["warp"] == {torch.float32}
    assert loss.dtype == torch.float32 and torch.isfinite(loss)
    assert all(torch.isfinite(p.grad).all() for p in depth_net.parameters() if p.grad is not None)


def test_disparity_spans_the_depth_range():
    trainer = load_trainer()
    depth = trainer.disparity_to_depth(torch.tensor([0.0, 0.5, 1.0]))
    assert depth[0] == pytest.approx(trainer.networks.MAX_DEPTH) and depth[2] == pytest.approx(
        trainer.networks.MIN_DEPTH
    )
    assert depth[0] > depth[1] > depth[2]


def test_mirrored_samples_train_with_the_mirrored_camera(sequence, tmp_path, monkeypatch):
    """The published code's defect: flipping images without flipping the intrinsics. Every
    camera the loss sees must be the camera of the images it sees: in a batch (one learned
    camera) a sample whose frames are mirrored holds that camera's flip (cx' = W - 1 - cx), the
    others the camera itself. The prior's cx is off centre, so the two differ."""
    trainer = load_trainer()
    seen = []
    real = trainer.compute_loss

    def spy(depth_net, pose_net, cameras, frames, *args):
        seen.append((cameras.detach().to(torch.float64), frames.detach().clone()))
        return real(depth_net, pose_net, cameras, frames, *args)

    monkeypatch.setattr(trainer.loop, "compute_loss", spy)
    prior = os.path.join(sequence, "mav0", "cam0", "calibration.json")
    argv = ["--model", "ucm", "--data", sequence, "--size", "64x48", "--epochs", "1",
            "--steps-per-epoch", "3", "--batch-size", "4", "--width", "8", "--quiet",
            "--init", prior, "--out", str(tmp_path)]  # fmt: skip
    trainer.train(argv)
    frames = trainer.load_sequence(sequence, (64, 48), None).frames
    assert abs(float(io.load(prior).cx) - 31.5) > 0.5
    counts = {True: 0, False: 0}
    for cameras, batch in seen:
        own = []
        for i in range(len(batch)):
            target = batch[i, 1, :1]  # the grey frame, broadcast to the networks' 3 channels
            plain = any(torch.equal(f, target) for f in frames)
            mirrored = any(torch.equal(f.flip(-1), target) for f in frames)
            assert plain != mirrored, "each target is a frame or its mirror"
            counts[mirrored] += 1
            own.append((cameras[i].flip() if mirrored else cameras[i]).params)
        for params in own[1:]:
            torch.testing.assert_close(params, own[0])
    assert counts[True] > 0 and counts[False] > 0


def test_oracle_poses_of_mirrored_samples_warp_the_mirrored_frames():
    """Mirroring the images mirrors camera space in x: the true T_src_tgt of a mirrored sample
    is M T M (M = diag(-1, 1, 1, 1)). With it, the mirrored camera and the mirrored depth, the
    mirrored source frame warps onto the mirrored target; with T itself it does not."""
    from unicam.synthetic import reference_camera as truth_of
    from unicam.warp import synthesize

    trainer = load_trainer()
    truth = truth_of("ds", (96, 64))
    sequence = trainer.synthetic_sequence(truth, (96, 64), 5, 0, 0.06, 0.05)
    camera = truth.to(torch.float32).flip()
    errors = {}
    for flip in (True, False):
        depth, poses = trainer.oracle(
            [sequence], [(0, 2)], torch.tensor([flip]), ["depth", "pose"], "cpu"
        )
        for k, T in zip((1, 3), poses, strict=True):
            source = sequence.frames[k : k + 1, :1].flip(-1)
            target = sequence.frames[2:3, :1].flip(-1)
            mirrored_depth = sequence.depth[2:3].flip(-1)
            warped, valid = synthesize(source, mirrored_depth, T, camera, camera, kind="range")
            errors[flip, k] = float((warped - target).abs()[valid].mean())
        if flip:
            assert torch.equal(depth, sequence.depth[2:3].flip(-1))
    assert max(errors[True, k] for k in (1, 3)) < 0.02, errors
    assert min(errors[False, k] for k in (1, 3)) > 2 * max(errors[True, k] for k in (1, 3))
