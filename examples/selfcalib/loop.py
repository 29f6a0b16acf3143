"""The training loop: networks, optimiser and schedule, batches, checkpoints and resuming."""

from __future__ import annotations

import math
import os
import random
import sys
import time

import torch

from . import report as reporting
from .cameras import build_cameras, original
from .cli import arguments
from .data import build_sequences
from .loss import compute_loss, oracle
from .networks import DepthNet, PoseNet


def save_checkpoint(path: str, state: dict) -> None:
    """Write ``state`` to ``path`` atomically (a crash mid-write keeps the previous one)."""
    torch.save(state, path + ".tmp")
    os.replace(path + ".tmp", path)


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
    truths = reporting.truths(sequences, args.model)

    def checkpoint(epoch: int) -> None:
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
        save_checkpoint(checkpoint_path, state)

    if not args.resume:
        checkpoint(0)  # a good checkpoint exists even if the first step goes wrong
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
                shown = reporting.describe(camera_set[names[0]].camera())
                bar.set_postfix_str(f"loss={last_loss:.4f} {shown}")
        if hasattr(bar, "close"):
            bar.close()
        if status != "finished":
            print(status, file=sys.stderr)
            break
        scheduler.step()
        learned = original(camera_set, sequences)
        rows = reporting.epoch_rows(epoch + 1, losses, learned, sequences)
        history.extend(rows)
        if not args.quiet:
            print(reporting.epoch_line(epoch + 1, args.epochs, rows, learned), flush=True)
        checkpoint(epoch + 1)
        reporting.write_history(args.out, history, names, truths)

    learned = original(camera_set, sequences)
    if status == "finished":
        reporting.write_calibration(args.out, learned, names)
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
        "sequences": reporting.sequence_entries(learned, sequences),
    }
    reporting.write_report(args.out, report)
    reporting.print_summary(report, learned)
    if status != "finished":
        raise SystemExit(status)
    return report
