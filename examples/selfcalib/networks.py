"""The depth and the pose network (plain torch, trained from scratch)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from unicam.geometry import so3_exp

MIN_DEPTH, MAX_DEPTH = 0.1, 100.0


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
    """Two frames in, ``T_src_tgt`` out: axis-angle and translation, both scaled by 0.01.

    ``T`` is float32 whatever the features' precision (under autocast).
    """

    def __init__(self, width: int = 32, rotation_scale: float = 0.01) -> None:
        super().__init__()
        # The rotation's own output scale (--rotation-scale): the translation's stays 0.01.
        self.rotation_scale = rotation_scale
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
        motion = self.head(x).float().mean((-1, -2))
        if self.rotation_scale == 0.01:
            motion = 0.01 * motion  # (one product: the default stays bit for bit as it was)
        else:
            motion = torch.cat((self.rotation_scale * motion[:, :3], 0.01 * motion[:, 3:]), 1)
        # The pose in float32 even under a bfloat16 autocast (--bf16): it feeds the warp.
        with torch.autocast(motion.device.type, enabled=False):
            T = torch.eye(4, dtype=motion.dtype, device=motion.device).repeat(len(motion), 1, 1)
            T = T.clone()
            T[:, :3, :3] = so3_exp(motion[:, :3])
            T[:, :3, 3] = motion[:, 3:]
        return T


class PairPoses(nn.Module):
    """Per-frame pose parameters in place of the pose network (``--pose-source frames``): one
    free 6-vector (axis-angle in radians, translation) per pair of frames ``gap`` apart,
    ``T_{t + gap <- t}``, from the identity. A sample at target ``t`` warps from ``t - gap``
    with ``T_{t - gap <- t} = inverse(pair[t - gap])`` and from ``t + gap`` with ``pair[t]``.
    """

    def __init__(self, frames: int, gap: int = 1) -> None:
        super().__init__()
        self.gap = gap
        self.motion = nn.Parameter(torch.zeros(max(frames - gap, 1), 6))

    def forward(self, targets: Tensor, flip: Tensor) -> list[Tensor]:
        """``targets (B,)`` long and ``flip (B,)`` bool: ``[T_prev_tgt, T_next_tgt]``, each
        ``(B, 4, 4)``, mirrored in x where flipped."""
        M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], device=flip.device))
        poses = []
        for pair, invert in ((targets - self.gap, True), (targets, False)):
            motion = self.motion[pair]
            T = torch.eye(4, device=motion.device).repeat(len(motion), 1, 1).clone()
            T[:, :3, :3] = so3_exp(motion[:, :3])
            T[:, :3, 3] = motion[:, 3:]
            if invert:
                T = torch.linalg.inv(T)
            poses.append(torch.where(flip[:, None, None], M @ T @ M, T))
        return poses


def disparity_to_depth(disparity: Tensor) -> Tensor:
    low, high = 1 / MAX_DEPTH, 1 / MIN_DEPTH
    return 1 / (low + (high - low) * disparity)
