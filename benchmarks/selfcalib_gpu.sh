#!/usr/bin/env bash
# Issue 5's GPU checks in one run, sized for a 10-minute device slot:
#   1. the trainer's steps per second and peak GPU memory at the paper's setting (384 x 256,
#      batch 16, width 32), with a few CPU steps in the same run for the ratio;
#   2. DS self-calibration on the synthetic room at that setting, intrinsics from the image
#      size only, for as many steps as fit about BUDGET_S seconds at the measured rate.
# Run from the repository root with unicam and its training extras installed:
#
#     bash benchmarks/selfcalib_gpu.sh [OUT]        # OUT defaults to runs/gpu
#
# Everything printed is also written under OUT (gpu.txt, speed.txt, accuracy.txt and the
# trainer's outputs in OUT/synthetic/ds). Environment: PYTHON (python), DEVICE (cuda),
# STEPS (31, of which 30 are timed; the CPU row takes 3), BUDGET_S (300), EXTRA (more trainer
# flags for both parts). A dry run on a CPU:
#     DEVICE=cpu STEPS=3 BUDGET_S=20 EXTRA="--size 96x64 --batch-size 2 --width 8" \
#         bash benchmarks/selfcalib_gpu.sh /tmp/gpu_dry
set -euo pipefail
out="${1:-runs/gpu}"
python="${PYTHON:-python}"
device="${DEVICE:-cuda}"
steps="${STEPS:-31}"
budget="${BUDGET_S:-300}"
read -r -a extra <<< "${EXTRA:-}"
mkdir -p "$out"
if command -v nvidia-smi > /dev/null; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$out/gpu.txt"
fi
devices="$device"
[ "$device" = cpu ] || devices="$device,cpu"
"$python" benchmarks/selfcalib_speed.py --devices "$devices" --steps "$steps" --cpu-steps 3 \
    "${extra[@]}" | tee "$out/speed.txt"
# The CPU preset's sequence and learning rates (the published CPU table's), at the paper's
# size, batch and width: 12 epochs, StepLR every 4, as many steps as the budget allows.
rate=$(grep '^{' "$out/speed.txt" | head -1 \
    | "$python" -c 'import json, sys; print(json.loads(sys.stdin.read())["steps_per_second"])')
per_epoch=$("$python" -c "print(max(10, int($rate * $budget / 12)))")
echo "steps per epoch: $per_epoch (12 epochs at $rate steps/s)" | tee "$out/accuracy.txt"
"$python" benchmarks/selfcalib_synthetic.py --models ds --device "$device" --size 384x256 \
    --batch-size 16 --width 32 --frames 400 --epochs 12 --steps-per-epoch "$per_epoch" \
    "${extra[@]}" --out "$out/synthetic" | tee -a "$out/accuracy.txt"
