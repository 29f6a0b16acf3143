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

The trainer's code is the package ``examples/selfcalib/`` beside this file (``cli``, ``data``,
``cameras``, ``networks``, ``loss``, ``distributed``, ``loop``, ``report``); this script is its
entry point and re-exports the names its users import (``train``, ``arguments``,
``compute_loss``, ...). Under ``torchrun`` it is one process of a DistributedDataParallel run
(docs/tutorials/selfcalib.md, "On several GPUs and several machines").
"""

from __future__ import annotations

import os
import sys

# The package sits beside this file. Run as a script, Python puts this folder on sys.path
# already; loaded from its path (importlib, as the tests and benchmarks do) it does not.
_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)

from selfcalib import cameras, cli, data, distributed, loop, loss, networks, report  # noqa: E402
from selfcalib.cameras import build_cameras, original  # noqa: E402
from selfcalib.cli import PRESETS, arguments, parse_size  # noqa: E402
from selfcalib.data import Sequence, build_sequences, load_sequence, synthetic_sequence  # noqa: E402
from selfcalib.loop import train  # noqa: E402
from selfcalib.loss import compute_loss, oracle, photometric, smoothness  # noqa: E402
from selfcalib.networks import DepthNet, PoseNet, disparity_to_depth  # noqa: E402
from selfcalib.report import describe, score, write_history  # noqa: E402

__all__ = [
    "PRESETS", "DepthNet", "PoseNet", "Sequence", "arguments", "build_cameras",
    "build_sequences", "cameras", "cli", "compute_loss", "data", "describe",
    "disparity_to_depth", "distributed", "load_sequence", "loop", "loss", "networks", "oracle",
    "original", "parse_size", "photometric", "report", "score", "smoothness",
    "synthetic_sequence", "train", "write_history",
]  # fmt: skip

if __name__ == "__main__":
    train()
