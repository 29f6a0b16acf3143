"""The loss: photometric (SSIM + L1, per-pixel minimum, auto-masking), edge-aware smoothness,
and for ``--oracle`` the synthetic sequence's true depth and poses."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from unicam import CameraModel
from unicam.warp import synthesize

from .networks import disparity_to_depth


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
    noise: Tensor | None = None,
    world=None,
):
    """frames, net_input: (B, 3 frames [previous, target, next], 3, H, W).

    ``depth`` (B, 1, H, W) range and ``poses`` (T_src_tgt (B, 4, 4) of the previous and the
    next frame) replace the networks' outputs when given (``--oracle``). ``noise`` (B, 2, H, W)
    standard normal breaks ties between the unwarped frames' loss and the warped ones' (drawn
    here when not given). With ``world`` (a ``distributed.World`` of several processes, each
    holding an equal share of the global batch) the photometric term is this process's sum
    over the global batch's count of supervised pixels, times the number of processes: DDP
    averages the processes' gradients, so they add up to the gradient of the mean over the
    global batch, as on one process. The smoothness terms are means over equal shares already.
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
    if noise is None:
        noise = torch.randn_like(identity)
    identity = identity + 1e-5 * noise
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
        if world is not None and world.distributed:
            count = world.sum(mask.sum()).clamp(min=1) / world.size
        else:
            count = mask.sum().clamp(min=1)
        photo = (best * mask).sum() / count
        total = total + photo
        if disparity is not None:
            smooth = smoothness(disparity, F.interpolate(target, disparity.shape[-2:]))
            total = total + smoothness_weight / 2**scale * smooth
    return total / len(scales)


def oracle(sequences, chosen, flip: Tensor, which: list[str], device, gap: int = 1):
    """The true range depth of the chosen targets and their true T_src_tgt to the frames
    ``gap`` before and after, mirrored with the flipped samples (None for what ``which`` leaves out)."""
    depth = poses = None
    if "depth" in which:
        depth = torch.stack([sequences[i].depth[t] for i, t in chosen]).to(device)
        depth = torch.where(flip[:, None, None, None], depth.flip(-1), depth)
    if "pose" in which:
        # Mirroring the image mirrors camera space in x: T becomes M T M, M = diag(-1, 1, 1, 1).
        M = torch.diag(torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=torch.float64))
        poses = []
        for k in (-gap, gap):
            T = torch.stack(
                [
                    torch.linalg.inv(sequences[i].poses[t + k]) @ sequences[i].poses[t]
                    for i, t in chosen
                ]
            )
            T = torch.where(flip.cpu()[:, None, None], M @ T @ M, T)
            poses.append(T.to(device, torch.float32))
    return depth, poses
