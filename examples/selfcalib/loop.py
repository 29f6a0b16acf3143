"""The training loop: networks, optimiser and schedule, batches, checkpoints and resuming."""

from __future__ import annotations

import inspect
import math
import os
import random
import sys
import time

import torch
from torch import nn

from unicam import MODELS

from . import distributed
from . import report as reporting
from .cameras import build_cameras, original
from .cli import arguments
from .data import GlobalBatches, build_sequences
from .geometry import start_from_geometry
from .loss import compute_loss, oracle
from .networks import DepthNet, PairPoses, PoseNet


def bfloat16(net: nn.Module, device_type: str):
    """``net`` run under a bfloat16 autocast, its outputs (a tensor or a list) in float32."""

    def run(*inputs):
        with torch.autocast(device_type, dtype=torch.bfloat16):
            outputs = net(*inputs)
        if isinstance(outputs, list):
            return [output.float() for output in outputs]
        return outputs.float()

    return run


class Networks(nn.Module):
    """The depth and the pose network as one module whose forward is the loss, so that DDP
    wraps one forward and one backward a step (the pose network runs twice in it). With
    ``bf16`` the networks run under a bfloat16 autocast; their outputs, the cameras, the warp
    and the loss stay float32."""

    def __init__(self, depth_net: nn.Module, pose_net: nn.Module, world, bf16=False) -> None:
        super().__init__()
        self.depth_net, self.pose_net, self.world, self.bf16 = depth_net, pose_net, world, bf16

    def forward(self, cameras, frames, net_input, smoothness_weight, depth, poses, noise):
        depth_net, pose_net = self.depth_net, self.pose_net
        if self.bf16:
            depth_net = bfloat16(depth_net, frames.device.type)
            pose_net = bfloat16(pose_net, frames.device.type)
        return compute_loss(
            depth_net,
            pose_net,
            cameras,
            frames,
            net_input,
            smoothness_weight,
            depth,
            poses,
            noise,
            self.world,
        )


def _buffer_sync(enabled: bool) -> dict:
    """DDP's option to broadcast rank 0's buffers before every forward. Global batch norm gives
    every process the same statistics, so they need none; with --batch-norm local they differ
    and rank 0's win. (Newer torch names the option forward_sync_buffers and warns on the old
    name, which older releases alone know.)"""
    options = inspect.signature(nn.parallel.DistributedDataParallel).parameters
    name = "forward_sync_buffers" if "forward_sync_buffers" in options else "broadcast_buffers"
    return {name: enabled}


def save_checkpoint(path: str, state: dict) -> None:
    """Write ``state`` to ``path`` atomically (a crash mid-write keeps the previous one)."""
    torch.save(state, path + ".tmp")
    os.replace(path + ".tmp", path)


def train(argv=None) -> dict:
    """Train as ``argv`` says (``sys.argv`` if None); the report (report.json's content).

    Started by torchrun it is one of the run's processes (see ``distributed``): each takes its
    share of every global batch, and only rank 0 writes and prints.
    """
    args = arguments(argv)
    world, device = distributed.setup(args.device)
    try:
        return _train(args, world, device)
    finally:
        distributed.teardown(world)


def _train(args, world: distributed.World, device: torch.device) -> dict:
    start_time = time.time()
    torch.manual_seed(args.seed)
    random.seed(args.seed)
    if world.main:
        os.makedirs(args.out, exist_ok=True)
    quiet = args.quiet or not world.main
    checkpoint_path = os.path.join(args.out, "checkpoint.pt")

    sequences = build_sequences(args)
    use_guard = args.guard == "on" or (args.guard == "auto" and args.init == "geometry")
    geometric = _geometric(args, sequences, world, quiet, use_guard)
    starts = {}
    if args.init == "geometry":
        starts = {n: g.camera for n, g in geometric.items() if g.camera is not None}
    camera_set = build_cameras(args, sequences, starts).to(device)
    guards = {n: g.guard for n, g in geometric.items() if g.guard is not None}
    if not (use_guard and world.main):
        guards = {}
    depth_net = DepthNet(args.width).to(device)
    pose_net = PoseNet(args.width, args.rotation_scale).to(device)
    if args.batch_norm == "global":
        distributed.global_batch_norm(depth_net, world)
        distributed.global_batch_norm(pose_net, world)
    lr_intrinsics = args.lr_intrinsics
    if args.init == "geometry":
        lr_intrinsics *= args.refine_lr_scale
    groups = [
        {"params": list(depth_net.parameters()) + list(pose_net.parameters()), "lr": args.lr},
        {"params": list(camera_set.parameters()), "lr": lr_intrinsics},
    ]
    pair_poses = None
    if args.pose_source == "frames":
        if world.distributed:
            raise SystemExit("--pose-source frames runs on one process")
        pair_poses = nn.ModuleList(PairPoses(len(s.frames), args.frame_gap) for s in sequences)
        pair_poses = pair_poses.to(device)
        groups.append({"params": list(pair_poses.parameters()), "lr": args.lr_poses})
    optimiser = torch.optim.Adam(groups)
    scheduler = torch.optim.lr_scheduler.StepLR(optimiser, args.lr_step, gamma=0.5)
    history: list[dict] = []
    first_epoch, step = 0, 0
    kept: dict[str, dict] = {}  # the guard's best camera of each sequence so far
    if args.resume:
        # Rank 0 reads the checkpoint it wrote (the other nodes of a multi-node run need not
        # see OUT) and hands it to the others; any number of processes may continue it.
        missing = world.broadcast(world.main and not os.path.isfile(checkpoint_path))
        if missing:
            raise SystemExit(f"--resume: no checkpoint at {checkpoint_path}")
        if not world.distributed:
            state = torch.load(checkpoint_path, map_location=device, weights_only=False)
        else:
            state = None
            if world.main:
                state = torch.load(checkpoint_path, map_location="cpu", weights_only=False)
            state = world.broadcast(state)
        depth_net.load_state_dict(state["depth_net"])
        if pair_poses is not None:
            pair_poses.load_state_dict(state["pair_poses"])
        pose_net.load_state_dict(state["pose_net"])
        camera_set.load_state_dict(state["cameras"])
        optimiser.load_state_dict(state["optimiser"])
        scheduler.load_state_dict(state["scheduler"])
        first_epoch, step, history = state["epoch"], state["step"], state["history"]
        kept = state.get("guard_kept", {})

    frames = [s.frames.to(device) for s in sequences]
    if args.oracle and any(s.depth is None or s.poses is None for s in sequences):
        raise SystemExit("--oracle needs the ground truth of the synthetic sequence (no --data)")
    gap = args.frame_gap
    if gap < 1 or any(len(s.frames) < 2 * gap + 1 for s in sequences):
        raise SystemExit(f"--frame-gap {gap}: must be at least 1 and leave 2 GAP + 1 frames")
    samples = [(i, t) for i, s in enumerate(sequences) for t in range(gap, len(s.frames) - gap)]
    sampler = GlobalBatches(
        samples,
        args.batch_size,
        args.seed,
        flip=not args.no_flip,
        weighting=args.sequence_sampling,
        rank=world.rank,
        world_size=world.size,
    )
    per_epoch = args.steps_per_epoch or max(1, len(sampler) // args.batch_size)
    names = [s.name for s in sequences]
    truths = reporting.truths(sequences, args.model)

    networks: nn.Module = Networks(depth_net, pose_net, world, args.bf16)
    if world.distributed:
        # The cameras stay outside DDP: which of them a step uses differs between processes
        # and they freeze for a warm-up, neither of which DDP's fixed set of parameters
        # allows; distributed.average_gradients reduces them. A network an oracle replaces
        # takes no gradient, which DDP must be told.
        networks = nn.parallel.DistributedDataParallel(
            networks,
            device_ids=[device.index] if device.type == "cuda" else None,
            find_unused_parameters=bool(args.oracle),
            **_buffer_sync(args.batch_norm == "local"),
        )
    camera_parameters = list(camera_set.parameters())
    noise_shape = (args.batch_size, 2, args.size[1], args.size[0])
    share = slice(world.rank * sampler.per_rank, (world.rank + 1) * sampler.per_rank)

    def digest() -> str:
        return distributed.state_digest(
            depth_net.state_dict(),
            pose_net.state_dict(),
            camera_set.state_dict(),
            optimiser.state_dict(),
        )

    def checkpoint(epoch: int) -> None:
        if not world.main:
            return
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
            "world_size": world.size,
        }
        if guards:
            state["guard_kept"] = kept
        if pair_poses is not None:
            state["pair_poses"] = pair_poses.state_dict()
        save_checkpoint(checkpoint_path, state)

    def guard_errors(epoch: int, learned: dict) -> dict[str, float]:
        """Each guarded sequence's guard error under ``learned``; the best camera is kept."""
        errors = {}
        for name, guard in guards.items():
            errors[name] = guard.error(learned[name])[0]
            if name not in kept or errors[name] < kept[name]["guard_px"]:
                params = learned[name].params.tolist()
                kept[name] = {"epoch": epoch, "guard_px": errors[name], "params": params}
        return errors

    start = original(camera_set, sequences)
    start_errors = guard_errors(0, start) if not args.resume else {}
    if start_errors and not quiet:
        print(
            "start: "
            + " | ".join(
                f"{n}: guard {e:.4f} px" + _mapping(start[n], sequences, n)
                for n, e in start_errors.items()
            ),
            flush=True,
        )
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
        # Every random choice of an epoch follows from (seed, epoch), on every process alike:
        # resuming is exact, on any number of processes.
        torch.manual_seed(args.seed * 100_003 + epoch)
        warmup = args.warmup_epochs
        if warmup is None:  # a start worth keeping (a file, the geometry) is frozen a while
            warmup = int(args.init not in (None, "size"))
            if args.init == "geometry":
                warmup = max(1, args.epochs // 2)
        frozen = epoch < warmup
        for name in camera_set:
            camera_set[name].freeze() if frozen else camera_set[name].unfreeze()
        sampler.set_epoch(epoch)
        bar = range(per_epoch)
        if tqdm is not None and not quiet:
            bar = tqdm(bar, desc=f"epoch {epoch + 1}/{args.epochs}", leave=False, file=sys.stdout)
        losses = []
        for index in bar:
            chosen, flip, jitter = sampler.batch(index)
            batch = torch.stack([frames[i][t - gap : t + gap + 1 : gap] for i, t in chosen])
            batch = batch.expand(-1, -1, 3, -1, -1)  # grey to the networks' 3 channels
            flip = flip.to(device)
            batch = torch.where(flip[:, None, None, None, None], batch.flip(-1), batch)
            # Colour jitter for the networks' input only; the loss sees the real frames.
            jitter = jitter.to(device)
            brightness = (0.8 + 0.4 * jitter[:, 0]).view(-1, 1, 1, 1, 1)
            contrast = (0.8 + 0.4 * jitter[:, 1]).view(-1, 1, 1, 1, 1)
            mean = batch.mean((1, 2, 3, 4), keepdim=True)
            net_input = ((batch - mean) * contrast + mean * brightness).clamp(0, 1)
            cameras = camera_set.batch([names[i] for i, _ in chosen], flip=flip)
            true_depth, true_poses = oracle(sequences, chosen, flip, args.oracle, device, gap)
            if pair_poses is not None and true_poses is None:
                by_sequence = [
                    pair_poses[i](torch.tensor([t], device=device), flip[j : j + 1])
                    for j, (i, t) in enumerate(chosen)
                ]
                true_poses = [torch.cat([p[k] for p in by_sequence]) for k in (0, 1)]
            # The tie-breaking noise of the global batch, drawn whole on every process (the
            # global generator is in step on all of them) and cut to this process's share.
            noise = torch.randn(noise_shape, device=device)[share]
            loss = networks(
                cameras,
                batch,
                net_input,
                args.smoothness,
                true_depth,
                true_poses,
                noise,
            )
            reported = world.mean(loss.detach())  # the global batch's loss, on every process
            if not torch.isfinite(reported):
                status = (
                    f"stopped: non-finite loss ({reported.item()}) at epoch {epoch + 1}, step "
                    f"{step + 1}; the last good checkpoint ({checkpoint_path}) is kept"
                )
                break
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            distributed.average_gradients(camera_parameters, world)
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
            last_loss = reported.item()  # waits for the device: the step times below are true
            step_times.append(time.perf_counter())
            losses.append(last_loss)
            if hasattr(bar, "set_postfix_str"):
                shown = reporting.describe(camera_set[names[0]].camera())
                bar.set_postfix_str(f"loss={last_loss:.4f} {shown}")
        if hasattr(bar, "close"):
            bar.close()
        if status != "finished":
            if world.main:
                print(status, file=sys.stderr)
            break
        scheduler.step()
        if world.distributed:
            if args.batch_norm == "local":  # each process's running statistics: keep rank 0's
                world.broadcast_buffers(depth_net)
                world.broadcast_buffers(pose_net)
            # Identical by construction (same start, averaged gradients, global batch norm);
            # checked, because rank 0's checkpoint stands for every process.
            digests = world.gather(digest())
            if len(set(digests)) != 1:
                status = (
                    f"stopped: the processes' networks, cameras or optimiser differ after "
                    f"epoch {epoch + 1} (state digests {digests}); the last good checkpoint "
                    f"({checkpoint_path}) is kept"
                )
                if world.main:
                    print(status, file=sys.stderr)
                break
        if world.main:
            learned = original(camera_set, sequences)
            rows = reporting.epoch_rows(epoch + 1, losses, learned, sequences)
            errors = guard_errors(epoch + 1, learned)
            for row in rows:
                if row["sequence"] in errors:
                    row["guard_px"] = errors[row["sequence"]]
            history.extend(rows)
            if not quiet:
                print(reporting.epoch_line(epoch + 1, args.epochs, rows, learned), flush=True)
            checkpoint(epoch + 1)
            reporting.write_history(args.out, history, names, truths)

    digests = world.gather(digest())
    learned = original(camera_set, sequences)
    # what is written: each guarded sequence's camera at the guard's best epoch
    written = dict(learned)
    for name, best in kept.items():
        written[name] = learned[name].from_params(
            torch.tensor(best["params"], dtype=torch.float64), learned[name].size
        )
    if status == "finished" and world.main:
        reporting.write_calibration(args.out, written, names)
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
        "world_size": world.size,
        "global_batch": args.batch_size,
        "per_rank_batch": sampler.per_rank,
        "backend": world.backend,
        "bf16": args.bf16,
        # Every process's SHA-256 of its networks, cameras and optimiser state at the end:
        # all equal when the processes stayed in step.
        "state_digests": digests,
        "init": args.init,
        "sequences": reporting.sequence_entries(written, sequences) if world.main else {},
    }
    if world.main:
        report["start"] = reporting.sequence_entries(start, sequences)
        for name, entry in report["start"].items():
            if name in start_errors:
                entry["guard_px"] = start_errors[name]
        for name, found in geometric.items():
            report["start"][name]["geometry"] = (
                {"refused": found.refused} if found.refused else found.report
            ) | {"seconds": found.seconds}
        if kept:
            report["final_learned"] = reporting.sequence_entries(learned, sequences)
            report["guard"] = {
                name: {"kept_epoch": best["epoch"], "guard_px": best["guard_px"]}
                for name, best in kept.items()
            }
    if world.main:
        reporting.write_report(args.out, report)
        reporting.print_summary(report, written)
    if status != "finished":
        raise SystemExit(status)
    return report


def _mapping(camera, sequences, name: str) -> str:
    truth = {s.name: s.truth for s in sequences}.get(name)
    if truth is None:
        return ""
    return f", mapping error {reporting.score(camera, truth)['mapping_error_px']:.3f} px"


def _geometric(args, sequences, world, quiet: bool, use_guard: bool) -> dict:
    """Each sequence's ``GeometricStart`` when the start or the guard needs one (computed by
    rank 0, the starting cameras given to every process), else nothing. The calibrator runs
    under a forked random state: the networks start as they would without it."""
    if args.init != "geometry" and not use_guard:
        return {}
    model = MODELS[args.model]
    found = {}
    if world.main:
        with torch.random.fork_rng(devices=[]):
            for sequence in sequences:
                found[sequence.name] = start_from_geometry(
                    sequence, model, args.holdout, guard_poses=args.guard_poses
                )
                result = found[sequence.name]
                if quiet:
                    continue
                if result.refused:
                    print(f"{sequence.name}: the calibrator refused: {result.refused}")
                else:
                    print(
                        f"{sequence.name}: geometric calibration {reporting.describe(result.camera)}"
                        f" ({result.seconds:.1f} s)"
                        + _mapping(result.camera, sequences, sequence.name),
                        flush=True,
                    )
            for name, result in found.items():
                if result.camera is not None and not result.report["reliable"]:
                    # kept as the start (closer than the size guess in every flagged case
                    # measured), but the user is told, quiet or not
                    role = "it starts from" if args.init == "geometry" else "behind its guard"
                    print(
                        f"warning: {name}: the geometric calibration {role} is flagged as "
                        "unreliable: " + "; ".join(result.report["warnings"]),
                        file=sys.stderr,
                        flush=True,
                    )
    if args.init == "geometry":
        for name, result in found.items():
            if result.camera is None:
                print(
                    f"--init geometry: the calibrator refused {name} ({result.refused}); it "
                    "starts from the size guess (--init size)",
                    file=sys.stderr,
                )
    cameras = world.broadcast({n: g.camera for n, g in found.items()})
    if not world.main:
        from .geometry import GeometricStart

        found = {n: GeometricStart(c, None) for n, c in cameras.items()}
    return found
