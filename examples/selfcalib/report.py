"""What a run reports: scores against a reference, the per-epoch history (OUT/intrinsics.csv,
OUT/intrinsics.png), OUT/report.json and the learned calibration files."""

from __future__ import annotations

import csv
import json
import os

import torch

import unicam.io
from unicam import CameraModel
from unicam.convert import mapping_error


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


def truths(sequences, model: str) -> dict[str, dict]:
    """Per sequence, the reference's parameter values, where the reference is of ``model``."""
    return {
        s.name: dict(zip(s.truth.param_names, s.truth.params.tolist(), strict=True))
        for s in sequences
        if s.truth is not None and s.truth.name == model
    }


def epoch_rows(epoch: int, losses: list[float], learned: dict, sequences) -> list[dict]:
    """The history's rows of one epoch, one per sequence: epoch, sequence, mean loss, every
    parameter at the original resolution and, with a reference, the mapping error."""
    rows = []
    for sequence in sequences:
        row = {"epoch": epoch, "sequence": sequence.name, "loss": sum(losses) / len(losses)}
        camera = learned[sequence.name]
        row.update(zip(camera.param_names, camera.params.tolist(), strict=True))
        if sequence.truth is not None:
            row["mapping_error_px"] = float(mapping_error(camera, sequence.truth))
        rows.append(row)
    return rows


def epoch_line(epoch: int, epochs: int, rows: list[dict], learned: dict) -> str:
    """The line printed after an epoch: loss, every sequence's camera and mapping error."""
    scored = [r for r in rows if "mapping_error_px" in r]
    if len(rows) == 1:
        errors = [f"{r['mapping_error_px']:.3f} px" for r in scored]
    else:
        errors = [f"{r['sequence']} {r['mapping_error_px']:.3f} px" for r in scored]
    guarded = [f"{r['guard_px']:.4f} px" for r in rows if "guard_px" in r]
    return (
        f"epoch {epoch}/{epochs} loss {rows[-1]['loss']:.4f} "
        + " | ".join(f"{n}: {describe(c)}" for n, c in learned.items())
        + (f" | mapping error {', '.join(errors)}" if errors else "")
        + (f" | guard {', '.join(guarded)}" if guarded else "")
    )


NOT_PARAMETERS = ("epoch", "sequence", "loss", "mapping_error_px", "guard_px")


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
    params = [k for k in history[0] if k not in NOT_PARAMETERS]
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
    if "guard_px" in history[0]:
        _draw_guard(plt, out, history, names)


def _draw_guard(plt, out: str, history: list[dict], names: list[str]) -> None:
    """OUT/guard.png: the guard's error (held-out tracks, no reference) beside the mapping
    error (against the reference, where there is one), per epoch."""
    fig, axes = plt.subplots(1, 2, figsize=(7, 2.6), squeeze=False)
    for sequence in names:
        rows = [r for r in history if r["sequence"] == sequence and "guard_px" in r]
        axes[0][0].plot([r["epoch"] for r in rows], [r["guard_px"] for r in rows], marker=".")
        scored = [r for r in rows if "mapping_error_px" in r]
        if scored:
            axes[0][1].plot(
                [r["epoch"] for r in scored], [r["mapping_error_px"] for r in scored], marker="."
            )
    axes[0][0].set_title("guard: held-out reprojection, px")
    axes[0][1].set_title("mapping error, px")
    for axis in axes[0]:
        axis.set_xlabel("epoch")
        axis.set_yscale("log")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "guard.png"), dpi=100)
    plt.close(fig)


def write_calibration(out: str, learned: dict[str, CameraModel], names: list[str]) -> None:
    """OUT/calibration.json (unicam JSON, the sequence's name in each camera's metadata) and
    OUT/calibration_basalt.json, the learned cameras at their original resolution."""
    cameras = [learned[name] for name in names]
    metadata = unicam.io.Metadata("unicam", cameras=[{"sequence": name} for name in names])
    unicam.io.save(os.path.join(out, "calibration.json"), cameras, metadata=metadata)
    # Basalt reads its own JSON (every model the trainer learns has a Basalt camera_type)
    unicam.io.save(os.path.join(out, "calibration_basalt.json"), cameras, "basalt")


def sequence_entries(learned: dict[str, CameraModel], sequences) -> dict[str, dict]:
    """report.json's ``sequences``: size, learned parameters and, with a reference, scores."""
    entries = {}
    for sequence in sequences:
        camera = learned[sequence.name]
        entry = {
            "size": list(sequence.size),
            "parameters": dict(zip(camera.param_names, camera.params.tolist(), strict=True)),
        }
        if sequence.truth is not None:
            entry.update(score(camera, sequence.truth))
        entries[sequence.name] = entry
    return entries


def write_report(out: str, report: dict) -> None:
    with open(os.path.join(out, "report.json"), "w") as file:
        json.dump(report, file, indent=2)


def print_summary(report: dict, learned: dict[str, CameraModel]) -> None:
    """The learned camera of each sequence, its reference and the mapping error (of the
    camera the learned stage started from and of the one written)."""
    for name, entry in report["sequences"].items():
        print(f"{name}: learned   {describe(learned[name])}")
        if "reference" in entry:
            print(
                f"{name}: reference "
                + " ".join(f"{k}={v:.4g}" for k, v in entry["reference"].items())
            )
        start = report.get("start", {}).get(name, {})
        if "mapping_error_px" in entry:
            before = start.get("mapping_error_px")
            print(
                f"{name}: mapping error {entry['mapping_error_px']:.3f} px"
                + (f" (the learned stage started at {before:.3f} px)" if before is not None else "")
            )
        if name in report.get("guard", {}):
            guard = report["guard"][name]
            final = report["final_learned"][name].get("mapping_error_px")
            print(
                f"{name}: the guard kept epoch {guard['kept_epoch']} (held-out reprojection "
                f"{guard['guard_px']:.4f} px, {start.get('guard_px', float('nan')):.4f} px at "
                "the start)"
                + (f"; the last epoch's camera was {final:.3f} px off" if final is not None else "")
            )
        geometry = start.get("geometry", {})
        if geometry.get("reliable") is False:
            print(
                f"{name}: warning: the geometric calibration was flagged as unreliable ("
                + "; ".join(geometry["warnings"])
                + ")"
            )
