"""Several processes (torchrun): the process group, batch norm over the global batch, the
cameras' gradients, and the check that every process holds the same state.

Without torchrun (no ``WORLD_SIZE`` in the environment, or a world of one) nothing here does
anything: ``World()`` is the single process and every method returns its input unchanged, so
a run on one process computes exactly what it computed before the trainer could use several.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import Tensor, nn


@dataclass
class World:
    """This process's place among the processes of a run."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0
    backend: str | None = None
    # A second process group for the batch norms' statistics, so that their collectives, which
    # run inside the autograd graph, never interleave with DDP's gradient buckets.
    norm_group: object = None

    @property
    def distributed(self) -> bool:
        return self.size > 1

    @property
    def main(self) -> bool:
        """The process that writes (progress bar, logs, plots, report, checkpoint)."""
        return self.rank == 0

    def mean(self, value: Tensor) -> Tensor:
        """``value`` averaged over the processes (a copy; the tensor itself on one process)."""
        if not self.distributed:
            return value
        value = value.detach().clone()
        dist.all_reduce(value)
        return value / self.size

    def sum(self, value: Tensor) -> Tensor:
        """``value`` summed over the processes (a copy; the tensor itself on one process)."""
        if not self.distributed:
            return value
        value = value.detach().clone()
        dist.all_reduce(value)
        return value

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    def broadcast_buffers(self, module: nn.Module) -> None:
        """Give every process rank 0's buffers of ``module`` (in place)."""
        if self.distributed:
            for buffer in module.buffers():
                dist.broadcast(buffer, src=0)

    def broadcast(self, value):
        """Rank 0's ``value`` (any picklable object), on every process."""
        if not self.distributed:
            return value
        values = [value]
        dist.broadcast_object_list(values, src=0)
        return values[0]

    def gather(self, value) -> list:
        """Every process's ``value`` (any picklable object), in rank order."""
        if not self.distributed:
            return [value]
        values = [None] * self.size
        dist.all_gather_object(values, value)
        return values


def setup(device: str) -> tuple[World, torch.device]:
    """Join the run torchrun started (its ``WORLD_SIZE``, ``RANK``, ``LOCAL_RANK``), or stay
    one process. The backend follows the device: NCCL for CUDA, gloo for the CPU. Under
    torchrun ``--device cuda`` means this process's GPU, ``cuda:LOCAL_RANK``."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    device = torch.device(device)
    if device.type == "cuda" and "LOCAL_RANK" in os.environ:
        if device.index is not None and size > 1:
            raise SystemExit(
                f"--device {device}: under torchrun give --device cuda; each process takes "
                "the GPU of its LOCAL_RANK"
            )
        device = torch.device("cuda", local_rank)
        torch.cuda.set_device(device)
    if size == 1:
        return World(), device
    backend = "nccl" if device.type == "cuda" else "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend, device_id=device if backend == "nccl" else None)
    world = World(dist.get_rank(), dist.get_world_size(), local_rank, backend)
    world.norm_group = dist.new_group(backend=backend)
    return world, device


def teardown(world: World) -> None:
    if world.distributed and dist.is_initialized():
        dist.destroy_process_group()


class _AllSum(torch.autograd.Function):
    """The sum over the processes, differentiable: the gradient of each process's input is
    the sum of all processes' gradients of the output (each used the same sum)."""

    @staticmethod
    def forward(ctx, tensor: Tensor, group) -> Tensor:
        ctx.group = group
        tensor = tensor.clone()
        dist.all_reduce(tensor, group=group)
        return tensor

    @staticmethod
    def backward(ctx, grad: Tensor):
        grad = grad.clone()
        dist.all_reduce(grad, group=ctx.group)
        return grad, None


class GlobalBatchNorm2d(nn.BatchNorm2d):
    """``nn.BatchNorm2d`` whose training statistics are those of the global batch, all
    processes together (``nn.SyncBatchNorm`` needs a GPU; this one runs on gloo too).

    Each process contributes its sample count, mean and sum of squared deviations of each
    channel; they are combined as in Chan et al.'s parallel variance (stable, no E[x^2] -
    E[x]^2) through an autograd-aware all-reduce, so the gradients flow across processes as
    they would through one batch (every process runs the same layers in the same order, so
    these collectives pair up). The running statistics get the global mean and unbiased
    variance, identical on every process. Outside training, or on one process, it is
    ``nn.BatchNorm2d``. Its state (names, shapes) is ``nn.BatchNorm2d``'s, so checkpoints
    move between numbers of processes.
    """

    group = None  # the process group, set by ``global_batch_norm``
    size = 1

    def forward(self, x: Tensor) -> Tensor:
        if not (self.training and self.size > 1):
            return super().forward(x)
        self._check_input_dim(x)
        channels = x.shape[1]
        data = x.float()
        count = data.numel() // channels
        mean = data.mean((0, 2, 3))
        squares = (data - mean[None, :, None, None]).square().sum((0, 2, 3))
        local = torch.cat((data.new_full((1,), float(count)), mean, squares))
        rank = dist.get_rank(self.group)
        rows = [torch.zeros_like(local) if r != rank else local for r in range(self.size)]
        table = _AllSum.apply(torch.stack(rows), self.group)  # (processes, 1 + 2C)
        counts, means, sums = table[:, :1], table[:, 1 : 1 + channels], table[:, 1 + channels :]
        total = counts.sum()
        global_mean = (counts * means).sum(0) / total
        deviations = (sums + counts * (means - global_mean).square()).sum(0)
        variance = deviations / total
        if self.track_running_stats:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                if self.momentum is None:
                    factor = 1.0 / float(self.num_batches_tracked)
                else:
                    factor = self.momentum
                unbiased = deviations / (total - 1).clamp(min=1)
                self.running_mean.lerp_(global_mean.to(self.running_mean.dtype), factor)
                self.running_var.lerp_(unbiased.to(self.running_var.dtype), factor)
        scale = torch.rsqrt(variance + self.eps)
        if self.affine:
            shift = self.bias - global_mean * scale * self.weight
            scale = scale * self.weight
        else:
            shift = -global_mean * scale
        return (data * scale[None, :, None, None] + shift[None, :, None, None]).to(x.dtype)


def global_batch_norm(module: nn.Module, world: World) -> nn.Module:
    """Turn every ``nn.BatchNorm2d`` of ``module`` into a ``GlobalBatchNorm2d`` over ``world``
    (in place: the same parameters and buffers; a no-op on one process)."""
    if not world.distributed:
        return module
    for child in module.modules():
        if type(child) is nn.BatchNorm2d:
            child.__class__ = GlobalBatchNorm2d
            child.group, child.size = world.norm_group, world.size
    return module


def average_gradients(parameters: list[nn.Parameter], world: World) -> None:
    """Average the gradients of ``parameters`` (the cameras, outside DDP) over the processes,
    as DDP does for the networks. A camera no process used this step keeps ``grad = None``
    (Adam then leaves it alone, as on one process); one that some used gets the mean over all,
    counting zero where it was not used."""
    if not world.distributed or not parameters:
        return
    reference = parameters[0]
    used = torch.tensor(
        [p.grad is not None for p in parameters], dtype=torch.float32, device=reference.device
    )
    grads = [
        (p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1).float()
        for p in parameters
    ]
    flat = torch.cat([used, *grads])
    dist.all_reduce(flat)
    offset = len(parameters)
    for index, p in enumerate(parameters):
        n = p.numel()
        if flat[index] > 0:
            p.grad = (flat[offset : offset + n] / world.size).reshape(p.shape).to(p.dtype)
        else:
            p.grad = None
        offset += n


def state_digest(*states: dict) -> str:
    """A SHA-256 of every tensor and number in ``states`` (state dicts, nested), for checking
    that all processes hold bit for bit the same networks, cameras and optimiser."""
    digest = hashlib.sha256()

    def visit(value) -> None:
        if isinstance(value, Tensor):
            digest.update(str((value.dtype, tuple(value.shape))).encode())
            data = value.detach().cpu().contiguous().reshape(-1)
            digest.update(data.view(torch.uint8).numpy().tobytes())
        elif isinstance(value, dict):
            for key in sorted(value, key=str):
                digest.update(str(key).encode())
                visit(value[key])
        elif isinstance(value, list | tuple):
            for item in value:
                visit(item)
        else:
            digest.update(repr(value).encode())

    for state in states:
        visit(state)
    return digest.hexdigest()
