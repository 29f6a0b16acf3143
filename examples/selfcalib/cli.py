"""The command line: flags and presets."""

from __future__ import annotations

import argparse

from unicam import cli as unicam_cli

DESCRIPTION = (
    "Self-calibration from raw video: learn a camera's intrinsics with depth and pose networks."
)


def parse_size(text: str) -> tuple[int, int]:
    """``unicam.cli.parse_size``, at least 32 x 32 (the depth network halves it five times)."""
    width, height = unicam_cli.parse_size(text)
    if width < 32 or height < 32:
        raise argparse.ArgumentTypeError(f"size must be at least 32x32, got {text!r}")
    return width, height


# ``--preset cpu``: the synthetic run sized for 2 CPU cores and about 10 minutes (the README's
# main job and benchmarks/selfcalib_synthetic.py). Flags given explicitly still win.
PRESETS = {
    "paper": {},
    "cpu": {
        "size": (128, 96),
        "frames": 100,
        "epochs": 12,
        "steps_per_epoch": 100,
        "batch_size": 4,
        "width": 16,
        "lr": 5e-4,
        "lr_intrinsics": 2e-2,
        "lr_step": 4,
        "rotation": 0.06,
        "translation": 0.05,
    },
}


def arguments(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=DESCRIPTION)
    p.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="paper",
        help="defaults for every other flag: the paper's (384x256, batch 16, 50 epochs) or "
        "'cpu' (a small synthetic run for 2 CPU cores, about 10 minutes)",
    )
    p.add_argument("--model", choices=["pinhole", "ucm", "eucm", "ds"], default="ds")
    p.add_argument("--data", action="append", default=[], help="sequence folder (repeatable)")
    p.add_argument("--size", type=parse_size, default=(384, 256), help="training WxH")
    p.add_argument("--epochs", type=int, default=50)
    p.add_argument(
        "--batch-size",
        type=int,
        default=16,
        help="the global batch: samples per step over all processes (under torchrun each "
        "process takes batch-size / nproc of them)",
    )
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/selfcalib")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument(
        "--init",
        default="geometry",
        help="where the intrinsics start: 'geometry' (the geometric calibrator, "
        "unicam.calib, on the same frames; the default), 'size' (the image-size guess) or a "
        "calibration file (frozen for the warm-up, as the geometric start is)",
    )
    p.add_argument(
        "--guard",
        choices=["auto", "on", "off"],
        default="auto",
        help="the reference-free guard: the reprojection error of tracks the calibrator did "
        "not fit, under each epoch's intrinsics; the camera written is the one it rates best "
        "(auto: on with --init geometry; on with another --init runs the calibrator for it)",
    )
    p.add_argument(
        "--guard-poses",
        choices=["fixed", "solved"],
        default="fixed",
        help="the guard's re-solve: 'fixed' holds the calibrator's keyframe poses and re-solves "
        "the held-out points (the poses pin the focal length); 'solved' re-solves the poses "
        "too (they absorb a focal error, so the guard then ranks by the distortion's shape)",
    )
    p.add_argument(
        "--refine-lr-scale",
        type=float,
        default=0.1,
        help="--init geometry: the intrinsics' learning rate times this (a refinement, not a "
        "search)",
    )
    p.add_argument(
        "--holdout",
        type=int,
        default=5,
        help="the guard keeps every HOLDOUT-th track out of the calibration",
    )
    p.add_argument(
        "--reference",
        action="append",
        default=[],
        help="calibration to score against (synthetic: its truth); once for every sequence, "
        "or once per --data, in the same order",
    )
    p.add_argument("--lr", type=float, default=2e-4, help="networks' learning rate")
    p.add_argument("--lr-intrinsics", type=float, default=1e-3)
    p.add_argument("--lr-step", type=int, default=30, help="StepLR step, epochs (gamma 0.5)")
    p.add_argument(
        "--warmup-epochs",
        type=int,
        default=None,
        help="epochs with frozen intrinsics (default: half the epochs with --init geometry, "
        "so that depth and pose learn on the calibrated camera first; 1 with a file; 0 with "
        "--init size)",
    )
    p.add_argument("--steps-per-epoch", type=int, default=0, help="0: one pass over the data")
    p.add_argument("--width", type=int, default=32, help="network width")
    p.add_argument("--smoothness", type=float, default=1e-3, help="edge-aware smoothness weight")
    p.add_argument("--frames", type=int, default=200, help="frames of the synthetic sequence")
    p.add_argument(
        "--rotation", type=float, default=0.035, help="synthetic: rotation per frame, radians"
    )
    p.add_argument(
        "--translation", type=float, default=0.03, help="synthetic: translation per frame, m"
    )
    p.add_argument("--max-frames", type=int, default=None, help="read at most this many")
    p.add_argument("--init-alpha", type=float, default=None, help="override the initial alpha")
    p.add_argument("--no-flip", action="store_true")
    p.add_argument(
        "--square-at-training-size",
        action="store_true",
        help="size-based guess with square pixels at the training size (the old guess) "
        "instead of in the original frames",
    )
    p.add_argument(
        "--oracle",
        action="append",
        choices=["depth", "pose"],
        default=[],
        help="diagnostic, synthetic sequence only: feed the true depth or the true poses in "
        "place of the network's (repeatable)",
    )
    p.add_argument(
        "--sequence-sampling",
        choices=["frames", "even"],
        default="frames",
        help="with several --data: 'frames' draws every frame once an epoch (sequences in "
        "proportion to their lengths), 'even' every sequence equally often (short ones repeat)",
    )
    p.add_argument(
        "--batch-norm",
        choices=["global", "local"],
        default="global",
        help="under torchrun: batch-norm statistics over the global batch (as one process "
        "computes them) or over each process's share (DDP's default, no communication)",
    )
    p.add_argument(
        "--bf16",
        action="store_true",
        help="run the depth and pose networks under a bfloat16 autocast (for GPUs that have "
        "it; the CPU runs it too, slowly); cameras, poses, warp and loss stay float32",
    )
    p.add_argument(
        "--frame-gap",
        type=int,
        default=1,
        help="the context frames of a target t are t - GAP and t + GAP (wider baselines)",
    )
    p.add_argument(
        "--rotation-scale",
        type=float,
        default=0.01,
        help="the pose network's output scale for rotation, radians (translation's is 0.01)",
    )
    p.add_argument(
        "--pose-source",
        choices=["net", "frames"],
        default="net",
        help="where the poses come from: the pose network, or free per-frame parameters (one "
        "6-vector per pair of frames GAP apart, learned at --lr-poses)",
    )
    p.add_argument("--lr-poses", type=float, default=5e-3, help="--pose-source frames' rate")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    preset, _ = p.parse_known_args(argv)
    p.set_defaults(**PRESETS[preset.preset])
    return p.parse_args(argv)
