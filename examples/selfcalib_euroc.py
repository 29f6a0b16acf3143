"""Self-calibration from raw video: learn a camera's intrinsics with depth and pose networks.

The reference trainer of unicam, after Fang et al. (ICRA 2022) on a monodepth2-style base: a
depth network (encoder-decoder, sigmoid disparity at 4 scales, upsampled to full resolution),
a pose network (two frames in, axis-angle + translation scaled by 0.01), the photometric loss
0.85 (1 - SSIM) / 2 + 0.15 L1 with the per-pixel minimum over the context frames and
auto-masking, edge-aware smoothness, and the intrinsics of each sequence learned through
``unicam.learn.LearnableCamera``. It avoids the published code's defects: flips flip the
intrinsics, every sequence has its own camera, the warp's validity masks keep the loss finite
as alpha approaches 1, and pixels are normalised one way only (``unicam.warp``).

    python examples/selfcalib_euroc.py --preset cpu --model ds --out runs/ds  # synthetic, CPU
    python examples/selfcalib_euroc.py --model eucm --data MH_01_easy --data V1_01_easy \\
        --size 384x256 --epochs 50 --device cuda --out runs/euroc
    python examples/selfcalib_euroc.py --model ucm --data seq --reference seq/mav0/cam0/calibration.json

Data: a EuRoC ASL folder (``mav0/cam0/data.csv`` + PNGs), a plain folder of frames (sorted by
name), or nothing: the built-in synthetic sequence rendered through ``--reference`` (or the
EuRoC reference camera of ``--model``), whose ground truth then scores the result.

Writes OUT/calibration.json (unicam JSON at the original resolution, one camera per sequence),
the same cameras as Basalt JSON in OUT/calibration_basalt.json,
OUT/report.json, OUT/intrinsics.csv and OUT/intrinsics.png (one row / curve per epoch) and
OUT/checkpoint.pt (``--resume`` continues from it).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import random
import sys
import time
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

import unicam.io
from unicam import MODELS, CameraModel
from unicam.convert import mapping_error, so3_exp
from unicam.learn import CameraSet, LearnableCamera
from unicam.synthetic import reference_camera, render_sequence
from unicam.warp import synthesize

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
MIN_DEPTH, MAX_DEPTH = 0.1, 100.0


# ---------------------------------------------------------------------------------------------
# data


@dataclass
class Sequence:
    name: str
    frames: Tensor  # (N, 3, H, W) float32 in [0, 1] at the training resolution
    size: tuple[int, int]  # the original (width, height)
    truth: CameraModel | None = None  # ground truth at `size` (the original resolution), if known
    # Where the pixels are square: the frames' own size (read from files), or for a synthetic
    # sequence the size of the camera it was rendered through before the resize to `size`.
    square_size: tuple[int, int] | None = None
    # The synthetic sequence's ground truth, for --oracle: (N, 1, H, W) range depth and
    # (N, 4, 4) T_world_cam.
    depth: Tensor | None = None
    poses: Tensor | None = None


def _read_image(path: str) -> Tensor:
    from PIL import Image

    with Image.open(path) as image:
        grey = image.convert("L")
        data = torch.frombuffer(bytearray(grey.tobytes()), dtype=torch.uint8)
        return data.reshape(grey.height, grey.width).float() / 255.0


def _resize(images: Tensor, size: tuple[int, int]) -> Tensor:
    width, height = size
    if images.shape[-2:] == (height, width):
        return images
    return F.interpolate(images, size=(height, width), mode="area")


def _frame_paths(path: str) -> list[str]:
    """The frames of a EuRoC ASL sequence (ordered by timestamp) or of a plain folder."""
    for candidate in (os.path.join(path, "mav0", "cam0"), path):
        table = os.path.join(candidate, "data.csv")
        if os.path.isfile(table):
            rows = []
            with open(table) as file:
                for row in csv.reader(file):
                    if row and not row[0].lstrip().startswith("#"):
                        rows.append((int(row[0]), os.path.join(candidate, "data", row[1].strip())))
            return [name for _, name in sorted(rows)]
    if os.path.isdir(path):
        names = sorted(n for n in os.listdir(path) if n.lower().endswith(IMAGE_EXTENSIONS))
        if names:
            return [os.path.join(path, n) for n in names]
    raise SystemExit(f"--data {path}: no mav0/cam0/data.csv and no image files found")


def load_sequence(path: str, size: tuple[int, int], max_frames: int | None) -> Sequence:
    paths = _frame_paths(path)[:max_frames]
    if len(paths) < 3:
        raise SystemExit(f"--data {path}: {len(paths)} frames; at least 3 are needed")
    frames, original = [], None
    for name in paths:
        image = _read_image(name)
        if original is None:
            original = (image.shape[1], image.shape[0])
        elif (image.shape[1], image.shape[0]) != original:
            raise SystemExit(f"{name}: size {tuple(image.shape)} differs from the first frame's")
        frames.append(_resize(image[None, None], size)[0])
    frames = torch.stack(frames).expand(-1, 3, -1, -1).contiguous()
    return Sequence(os.path.basename(os.path.normpath(path)), frames, original)


def synthetic_sequence(
    truth: CameraModel, size, frames: int, seed: int, rotation: float, translation: float
) -> Sequence:
    sequence = render_sequence(
        truth.to(torch.float32),
        frames=frames,
        seed=seed,
        size=size,
        rotation=rotation,
        translation=translation,
    )
    images = sequence.images.expand(-1, 3, -1, -1).contiguous()
    return Sequence(
        "synthetic",
        images,
        sequence.camera.size,
        truth.resize(size),
        depth=sequence.depth,
        poses=sequence.poses,
    )


# ---------------------------------------------------------------------------------------------
# networks (plain torch)


def conv(cin: int, cout: int, stride: int = 1, norm: bool = False) -> nn.Sequential:
    """3 x 3 convolution, reflection padded, ELU; batch-normalised in the encoders, which train
    from scratch here (monodepth2's start from a pretrained, batch-normalised ResNet)."""
    layers = [nn.ReflectionPad2d(1), nn.Conv2d(cin, cout, 3, stride, bias=not norm)]
    if norm:
        layers.append(nn.BatchNorm2d(cout))
    return nn.Sequential(*layers, nn.ELU(inplace=True))


class DepthNet(nn.Module):
    """A U-Net: five stride-2 stages down, four disparity outputs (sigmoid) on the way up."""

    def __init__(self, width: int = 32) -> None:
        super().__init__()
        channels = [width // 2, width, 2 * width, 4 * width, 8 * width]
        self.encoder = nn.ModuleList()
        cin = 3
        for c in channels:
            self.encoder.append(nn.Sequential(conv(cin, c, 2, norm=True), conv(c, c, norm=True)))
            cin = c
        self.up = nn.ModuleList()
        self.fuse = nn.ModuleList()
        self.heads = nn.ModuleDict()
        decoder = [c // 2 for c in channels]
        for level in range(4, -1, -1):
            cout = max(decoder[level], 8)
            self.up.append(conv(cin, cout))
            skip = channels[level - 1] if level > 0 else 0
            self.fuse.append(conv(cout + skip, cout))
            if level < 4:
                self.heads[str(level)] = nn.Conv2d(cout, 1, 3, padding=1, padding_mode="reflect")
            cin = cout

    def forward(self, image: Tensor) -> list[Tensor]:
        features, x = [], image - 0.45
        for stage in self.encoder:
            x = stage(x)
            features.append(x)
        x = features[-1]
        outputs = {}
        for index, level in enumerate(range(4, -1, -1)):
            x = F.interpolate(self.up[index](x), scale_factor=2.0, mode="nearest")
            if level > 0:
                skip = features[level - 1]
                x = F.interpolate(x, size=skip.shape[-2:], mode="nearest")
                x = torch.cat((x, skip), 1)
            else:
                x = F.interpolate(x, size=image.shape[-2:], mode="nearest")
            x = self.fuse[index](x)
            if str(level) in self.heads:
                outputs[level] = torch.sigmoid(self.heads[str(level)](x))
        return [outputs[level] for level in range(4)]  # full resolution first


class PoseNet(nn.Module):
    """Two frames in, ``T_src_tgt`` out: axis-angle and translation, both scaled by 0.01."""

    def __init__(self, width: int = 32) -> None:
        super().__init__()
        channels = [width // 2, width, 2 * width, 4 * width, 8 * width]
        layers, cin = [], 6
        for c in channels:
            layers += [
                nn.Conv2d(cin, c, 3, 2, 1, bias=False),
                nn.BatchNorm2d(c),
                nn.ReLU(inplace=True),
            ]
            cin = c
        self.features = nn.Sequential(*layers)
        self.head = nn.Conv2d(cin, 6, 1)

    def forward(self, target: Tensor, source: Tensor) -> Tensor:
        x = self.features(torch.cat((target, source), 1) - 0.45)
        motion = 0.01 * self.head(x).mean((-1, -2))
        T = torch.eye(4, dtype=motion.dtype, device=motion.device).repeat(len(motion), 1, 1)
        T = T.clone()
        T[:, :3, :3] = so3_exp(motion[:, :3])
        T[:, :3, 3] = motion[:, 3:]
        return T


def disparity_to_depth(disparity: Tensor) -> Tensor:
    low, high = 1 / MAX_DEPTH, 1 / MIN_DEPTH
    return 1 / (low + (high - low) * disparity)


# ---------------------------------------------------------------------------------------------
# loss


def photometric(a: Tensor, b: Tensor) -> Tensor:
    import kornia

    ssim = kornia.metrics.ssim(a, b, 3)
    dssim = ((1 - ssim) / 2).clamp(0, 1).mean(1, keepdim=True)
    return 0.85 * dssim + 0.15 * (a - b).abs().mean(1, keepdim=True)


def smoothness(disparity: Tensor, image: Tensor) -> Tensor:
    disparity = disparity / (disparity.mean((2, 3), keepdim=True) + 1e-7)
    dx = (disparity[..., :, :-1] - disparity[..., :, 1:]).abs()
    dy = (disparity[..., :-1, :] - disparity[..., 1:, :]).abs()
    ix = (image[..., :, :-1] - image[..., :, 1:]).abs().mean(1, keepdim=True)
    iy = (image[..., :-1, :] - image[..., 1:, :]).abs().mean(1, keepdim=True)
    return (dx * torch.exp(-ix)).mean() + (dy * torch.exp(-iy)).mean()


def compute_loss(
    depth_net,
    pose_net,
    cameras: CameraModel,
    frames: Tensor,
    net_input: Tensor,
    smoothness_weight: float = 1e-3,
    depth: Tensor | None = None,
    poses: list[Tensor] | None = None,
):
    """frames, net_input: (B, 3 frames [previous, target, next], 3, H, W).

    ``depth`` (B, 1, H, W) range and ``poses`` (T_src_tgt (B, 4, 4) of the previous and the
    next frame) replace the networks' outputs when given (``--oracle``).
    """
    target = frames[:, 1]
    if depth is None:
        disparities = depth_net(net_input[:, 1])
        # (range at full resolution, the scale's own disparity for the smoothness term)
        scales = [
            (disparity_to_depth(F.interpolate(d, size=target.shape[-2:], mode="bilinear")), d)
            for d in disparities
        ]
    else:
        scales = [(depth, None)]  # the true depth: one scale, nothing to smooth
    if poses is None:
        poses = [pose_net(net_input[:, 1], net_input[:, k]) for k in (0, 2)]
    identity = torch.cat([photometric(frames[:, k], target) for k in (0, 2)], 1)
    identity = identity + 1e-5 * torch.randn_like(identity)
    total = 0.0
    for scale, (ranges, disparity) in enumerate(scales):
        losses = []
        for k, T in zip((0, 2), poses, strict=True):
            warped, valid = synthesize(frames[:, k], ranges, T, cameras, cameras, kind="range")
            loss = photometric(warped, target)
            losses.append(torch.where(valid, loss, torch.full_like(loss, 1e3)))
        combined = torch.cat((identity, torch.cat(losses, 1)), 1)
        best, index = combined.min(1, keepdim=True)
        mask = (index >= identity.shape[1]) & (best < 1e3)
        photo = (best * mask).sum() / mask.sum().clamp(min=1)
        total = total + photo
        if disparity is not None:
            smooth = smoothness(disparity, F.interpolate(target, disparity.shape[-2:]))
            total = total + smoothness_weight / 2**scale * smooth
    return total / len(scales)


# ---------------------------------------------------------------------------------------------
# training


def oracle(sequences, chosen, flip: Tensor, which: list[str], device):
    """The true range depth of the chosen targets and their true T_src_tgt to the previous and
    the next frame, mirrored with the flipped samples (None for what ``which`` leaves out)."""
    depth = poses = None
    if "depth" in which:
        depth = torch.stack([sequences[i].depth[t] for i, t in chosen]).to(device)
        depth = torch.where(flip[:, None, None, None], depth.flip(-1), depth)
    if "pose" in which:
        # Mirroring the image mirrors camera space in x: T becomes M T M, M = diag(-1, 1, 1, 1).
        M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=torch.float64))
        poses = []
        for k in (-1, 1):
            T = torch.stack(
                [
                    torch.linalg.inv(sequences[i].poses[t + k]) @ sequences[i].poses[t]
                    for i, t in chosen
                ]
            )
            T = torch.where(flip.cpu()[:, None, None], M @ T @ M, T)
            poses.append(T.to(device, torch.float32))
    return depth, poses


def parse_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"size must be WxH, for example 384x256; got {text!r}"
        ) from None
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
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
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
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="runs/selfcalib")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--init", help="start from a prior calibration (frozen for the warm-up)")
    p.add_argument("--reference", help="calibration to score against (synthetic: its truth)")
    p.add_argument("--lr", type=float, default=2e-4, help="networks' learning rate")
    p.add_argument("--lr-intrinsics", type=float, default=1e-3)
    p.add_argument("--lr-step", type=int, default=30, help="StepLR step, epochs (gamma 0.5)")
    p.add_argument(
        "--warmup-epochs",
        type=int,
        default=None,
        help="epochs with frozen intrinsics (default 1 with --init, else 0)",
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
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    preset, _ = p.parse_known_args(argv)
    p.set_defaults(**PRESETS[preset.preset])
    return p.parse_args(argv)


def build_sequences(args) -> list[Sequence]:
    reference = unicam.io.load(args.reference) if args.reference else None
    if isinstance(reference, list):
        reference = reference[0]
    if not args.data:
        truth = reference if reference is not None else reference_camera(args.model, args.size)
        if truth.size is None:
            raise SystemExit("--reference: the calibration has no image size")
        sequence = synthetic_sequence(
            truth, args.size, args.frames, args.seed, args.rotation, args.translation
        )
        # Rendered at the training size through the resized truth; its pixels are square at
        # the truth's own size (EuRoC's 752 x 480 for the built-in reference cameras).
        native = reference if reference is not None else reference_camera(args.model)
        sequence.square_size = native.size
        return [sequence]
    sequences = [load_sequence(path, args.size, args.max_frames) for path in args.data]
    names = [s.name for s in sequences]
    if len(set(names)) != len(names):
        for index, sequence in enumerate(sequences):
            sequence.name = f"{index}_{sequence.name}"
    if reference is not None:
        for sequence in sequences:
            sequence.truth = reference.resize(sequence.size)
    return sequences


def build_cameras(args, sequences) -> CameraSet:
    model = MODELS[args.model]
    prior = None
    if args.init:
        prior = unicam.io.load(args.init)
        prior = prior[0] if isinstance(prior, list) else prior
        if type(prior) is not model:
            raise SystemExit(f"--init holds a {prior.name} camera but --model is {args.model}")
    # One raw unit moves a focal length by 100 px at 384 x 256 (the paper's setting) and
    # proportionally less on smaller images, so --lr-intrinsics means the same at any size.
    scale = 100.0 * sum(args.size) / 640
    cameras = {}
    for sequence in sequences:
        if prior is not None:
            camera = LearnableCamera.from_camera(
                prior.resize(sequence.size), args.size, scale=scale
            )
        else:
            # The size-based guess (fx = fy = (W + H) / 2, c at the centre) belongs where the
            # pixels are square, the original frames, and is then resized to the training size.
            # Made at the training size it would assume square pixels there, and start fy / fx
            # wrong by the resize's aspect change (1.17 for 752 x 480 -> 128 x 96), a direction
            # the joint training hardly corrects.
            square = sequence.square_size or sequence.size
            if args.square_at_training_size:
                square = args.size
            guess = LearnableCamera.from_size(model, square).camera()
            camera = LearnableCamera.from_camera(guess, args.size, scale=scale)  # resizes
        if args.init_alpha is not None and "alpha" in model.param_names:
            values = camera.camera().params.clone()
            values[model.param_names.index("alpha")] = args.init_alpha
            camera = LearnableCamera(model, args.size, values, scale=scale)
        cameras[sequence.name] = camera
    return CameraSet(cameras)


def original(camera_set: CameraSet, sequences) -> dict[str, CameraModel]:
    return {s.name: camera_set[s.name].camera(s.size) for s in sequences}


def describe(camera: CameraModel) -> str:
    values = camera.params.tolist()
    return " ".join(f"{n}={v:.4g}" for n, v in zip(camera.param_names, values, strict=True))


def score(camera: CameraModel, truth: CameraModel) -> dict:
    truth = truth.to(torch.float64)
    errors = {
        name: float(camera.params[i] - truth.params[i]) for i, name in enumerate(camera.param_names)
    }
    result = {"parameter_errors": errors}
    if type(truth) is type(camera):
        result["reference"] = dict(zip(truth.param_names, truth.params.tolist(), strict=True))
    result["mapping_error_px"] = float(mapping_error(camera, truth, camera.size))
    return result


def write_history(
    out: str, history: list[dict], names: list[str], truths: dict[str, dict] | None = None
) -> None:
    """OUT/intrinsics.csv and OUT/intrinsics.png; ``truths`` (per sequence, parameter name to
    value, when a reference of the same model is known) draws each true value dashed."""
    if not history:
        return
    with open(os.path.join(out, "intrinsics.csv"), "w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    params = [k for k in history[0] if k not in ("epoch", "sequence", "loss", "mapping_error_px")]
    fig, axes = plt.subplots(1, len(params), figsize=(3 * len(params), 2.6), squeeze=False)
    for axis, name in zip(axes[0], params, strict=True):
        for sequence in names:
            rows = [r for r in history if r["sequence"] == sequence]
            line = axis.plot(
                [r["epoch"] for r in rows], [r[name] for r in rows], marker=".", label=sequence
            )[0]
            if truths and name in truths.get(sequence, {}):
                axis.axhline(truths[sequence][name], color=line.get_color(), linestyle="--")
        axis.set_title(name)
        axis.set_xlabel("epoch")
    axes[0][0].legend(fontsize="small")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "intrinsics.png"), dpi=100)
    plt.close(fig)


def train(argv=None) -> dict:
    args = arguments(argv)
    start_time = time.time()
    torch.manual_seed(args.seed)
    random.seed(args.seed)
    device = torch.device(args.device)
    os.makedirs(args.out, exist_ok=True)
    checkpoint_path = os.path.join(args.out, "checkpoint.pt")

    sequences = build_sequences(args)
    camera_set = build_cameras(args, sequences).to(device)
    depth_net = DepthNet(args.width).to(device)
    pose_net = PoseNet(args.width).to(device)
    optimiser = torch.optim.Adam(
        [
            {"params": list(depth_net.parameters()) + list(pose_net.parameters()), "lr": args.lr},
            {"params": list(camera_set.parameters()), "lr": args.lr_intrinsics},
        ]
    )
    scheduler = torch.optim.lr_scheduler.StepLR(optimiser, args.lr_step, gamma=0.5)
    history: list[dict] = []
    first_epoch, step = 0, 0
    if args.resume:
        if not os.path.isfile(checkpoint_path):
            raise SystemExit(f"--resume: no checkpoint at {checkpoint_path}")
        state = torch.load(checkpoint_path, map_location=device, weights_only=False)
        depth_net.load_state_dict(state["depth_net"])
        pose_net.load_state_dict(state["pose_net"])
        camera_set.load_state_dict(state["cameras"])
        optimiser.load_state_dict(state["optimiser"])
        scheduler.load_state_dict(state["scheduler"])
        first_epoch, step, history = state["epoch"], state["step"], state["history"]

    frames = [s.frames.to(device) for s in sequences]
    if args.oracle and any(s.depth is None or s.poses is None for s in sequences):
        raise SystemExit("--oracle needs the ground truth of the synthetic sequence (no --data)")
    samples = [(i, t) for i, s in enumerate(sequences) for t in range(1, len(s.frames) - 1)]
    per_epoch = args.steps_per_epoch or max(1, len(samples) // args.batch_size)
    names = [s.name for s in sequences]
    truths = {
        s.name: dict(zip(s.truth.param_names, s.truth.params.tolist(), strict=True))
        for s in sequences
        if s.truth is not None and s.truth.name == args.model
    }

    def save_checkpoint(epoch: int) -> None:
        state = {
            "depth_net": depth_net.state_dict(),
            "pose_net": pose_net.state_dict(),
            "cameras": camera_set.state_dict(),
            "optimiser": optimiser.state_dict(),
            "scheduler": scheduler.state_dict(),
            "epoch": epoch,
            "step": step,
            "history": history,
            "args": vars(args),
        }
        torch.save(state, checkpoint_path + ".tmp")
        os.replace(checkpoint_path + ".tmp", checkpoint_path)

    if not args.resume:
        save_checkpoint(0)  # a good checkpoint exists even if the first step goes wrong
    try:
        from tqdm import tqdm
    except ImportError:  # the progress bar is a convenience
        tqdm = None
    status, last_loss = "finished", math.nan
    step_times: list[float] = []  # when each step of this process ended
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    for epoch in range(first_epoch, args.epochs):
        # Every random choice of an epoch follows from (seed, epoch): resuming is exact.
        generator = torch.Generator().manual_seed(args.seed * 100_003 + epoch)
        torch.manual_seed(args.seed * 100_003 + epoch)
        warmup = args.warmup_epochs if args.warmup_epochs is not None else int(bool(args.init))
        frozen = epoch < warmup
        for name in camera_set:
            camera_set[name].freeze() if frozen else camera_set[name].unfreeze()
        order = torch.randperm(len(samples), generator=generator)
        bar = range(per_epoch)
        if tqdm is not None and not args.quiet:
            bar = tqdm(bar, desc=f"epoch {epoch + 1}/{args.epochs}", leave=False, file=sys.stdout)
        losses = []
        for index in bar:
            chosen = [
                samples[int(order[(index * args.batch_size + j) % len(samples)])]
                for j in range(args.batch_size)
            ]
            batch = torch.stack([frames[i][t - 1 : t + 2] for i, t in chosen])
            flip = torch.zeros(len(chosen), dtype=torch.bool)
            if not args.no_flip:
                flip = torch.rand(len(chosen), generator=generator) < 0.5
            flip = flip.to(device)
            batch = torch.where(flip[:, None, None, None, None], batch.flip(-1), batch)
            # Colour jitter for the networks' input only; the loss sees the real frames.
            jitter = torch.rand(len(chosen), 2, generator=generator).to(device)
            brightness = (0.8 + 0.4 * jitter[:, 0]).view(-1, 1, 1, 1, 1)
            contrast = (0.8 + 0.4 * jitter[:, 1]).view(-1, 1, 1, 1, 1)
            mean = batch.mean((1, 2, 3, 4), keepdim=True)
            net_input = ((batch - mean) * contrast + mean * brightness).clamp(0, 1)
            cameras = camera_set.batch([names[i] for i, _ in chosen], flip=flip)
            true_depth, true_poses = oracle(sequences, chosen, flip, args.oracle, device)
            loss = compute_loss(
                depth_net,
                pose_net,
                cameras,
                batch,
                net_input,
                args.smoothness,
                true_depth,
                true_poses,
            )
            if not torch.isfinite(loss):
                status = (
                    f"stopped: non-finite loss ({loss.item()}) at epoch {epoch + 1}, step "
                    f"{step + 1}; the last good checkpoint ({checkpoint_path}) is kept"
                )
                break
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            grads = [
                p.grad for g in optimiser.param_groups for p in g["params"] if p.grad is not None
            ]
            if not all(torch.isfinite(g).all() for g in grads):
                status = (
                    f"stopped: non-finite gradient at epoch {epoch + 1}, step {step + 1}; "
                    f"the last good checkpoint ({checkpoint_path}) is kept"
                )
                break
            optimiser.step()
            step += 1
            last_loss = loss.item()  # waits for the device, so the step times below are true
            step_times.append(time.perf_counter())
            losses.append(last_loss)
            if hasattr(bar, "set_postfix_str"):
                shown = describe(camera_set[names[0]].camera())
                bar.set_postfix_str(f"loss={last_loss:.4f} {shown}")
        if hasattr(bar, "close"):
            bar.close()
        if status != "finished":
            print(status, file=sys.stderr)
            break
        scheduler.step()
        learned = original(camera_set, sequences)
        for sequence in sequences:
            row = {"epoch": epoch + 1, "sequence": sequence.name, "loss": sum(losses) / len(losses)}
            row.update(
                zip(
                    learned[sequence.name].param_names,
                    learned[sequence.name].params.tolist(),
                    strict=True,
                )
            )
            if sequence.truth is not None:
                row["mapping_error_px"] = float(
                    mapping_error(learned[sequence.name], sequence.truth)
                )
            history.append(row)
        if not args.quiet:
            print(
                f"epoch {epoch + 1}/{args.epochs} loss {row['loss']:.4f} "
                + " | ".join(f"{n}: {describe(c)}" for n, c in learned.items())
                + (
                    f" | mapping error {row['mapping_error_px']:.3f} px"
                    if "mapping_error_px" in row
                    else ""
                ),
                flush=True,
            )
        save_checkpoint(epoch + 1)
        write_history(args.out, history, names, truths)

    learned = original(camera_set, sequences)
    cameras = [learned[name] for name in names]
    metadata = unicam.io.Metadata("unicam", cameras=[{"sequence": name} for name in names])
    if status == "finished":
        unicam.io.save(os.path.join(args.out, "calibration.json"), cameras, metadata=metadata)
        # Basalt reads its own JSON (every model the trainer learns has a Basalt camera_type)
        unicam.io.save(os.path.join(args.out, "calibration_basalt.json"), cameras, "basalt")
    report = {
        "status": status,
        "model": args.model,
        "size": list(args.size),
        "epochs": args.epochs,
        "steps": step,
        "final_loss": last_loss,
        "wall_time_s": time.time() - start_time,
        # Steps per second after the first step (which pays for allocation and kernel choice),
        # between epochs' bookkeeping included.
        "steps_per_second": (
            (len(step_times) - 1) / (step_times[-1] - step_times[0])
            if len(step_times) > 1
            else None
        ),
        "peak_gpu_memory_bytes": (
            torch.cuda.max_memory_allocated(device) if device.type == "cuda" else None
        ),
        "sequences": {},
    }
    for sequence in sequences:
        camera = learned[sequence.name]
        entry = {
            "size": list(sequence.size),
            "parameters": dict(zip(camera.param_names, camera.params.tolist(), strict=True)),
        }
        if sequence.truth is not None:
            entry.update(score(camera, sequence.truth))
        report["sequences"][sequence.name] = entry
    with open(os.path.join(args.out, "report.json"), "w") as file:
        json.dump(report, file, indent=2)
    for name, entry in report["sequences"].items():
        print(f"{name}: learned   {describe(learned[name])}")
        if "reference" in entry:
            print(
                f"{name}: reference "
                + " ".join(f"{k}={v:.4g}" for k, v in entry["reference"].items())
            )
        if "mapping_error_px" in entry:
            print(f"{name}: mapping error {entry['mapping_error_px']:.3f} px")
    if status != "finished":
        raise SystemExit(status)
    return report


if __name__ == "__main__":
    train()
