"""The geometric calibrator (``unicam.calib``) on synthetic sequences: accuracy, time, cost.

    python benchmarks/calibrate.py                  # every row (renders what is not cached)
    python benchmarks/calibrate.py --rows main      # a group: main, small, noisy, other, cost
    python benchmarks/calibrate.py --render-only    # fill the cache, calibrate nothing
    python benchmarks/calibrate.py --list           # the rows and whether they are cached

Each row renders a sequence of the synthetic room (``unicam.synthetic``) through a known
camera, calibrates it from the size guess alone with ``unicam.calib.calibrate`` and reports
the mapping error against the truth (``unicam.convert.mapping_error``) beside the start's,
the time taken and the report's own numbers (reprojection error of the tracks, the predicted
mapping-error 1 sigma, frames, keyframes, tracks). Frames go through 8-bit quantisation, as
a camera's would. The ``cost`` group times the calibrator against the sequence length.

Rendering is slow on a CPU (about 2.5 s a frame at 752 x 480 with 2 x 2 rays a pixel, 9 s
with 4 x 4, on 2 loaded cores), so rendered sequences are cached under benchmarks/cache/
(git-ignored; delete it to render afresh): a second run only calibrates. Results go to
benchmarks/calibrate.json and the table to docs/generated/calibrate.md (docs/benchmarks.md
includes it).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from unicam import DS, EUCM, RadTan, io  # noqa: E402
from unicam.synthetic import Room, add_noise, reference_camera, render_sequence  # noqa: E402

CACHE = HERE / "cache"
OUT_JSON = HERE / "calibrate.json"
OUT_MARKDOWN = ROOT / "docs" / "generated" / "calibrate.md"


def _t265_kb4(size: tuple[int, int]):
    """Basalt's RealSense T265 cam0 (KB4, 848 x 800, 156 degrees across 752 pixels), cropped
    about its centre to 752 x 480 and then resized to ``size``."""
    cam0 = io.load(ROOT / "tests" / "data" / "basalt" / "t265_kb4_calib.json")[0]
    cropped = cam0.crop(((848 - 752) // 2, (800 - 480) // 2), (752, 480))
    return cropped.resize(size)


def truth(kind: str, size: tuple[int, int]):
    """The ground-truth camera of a row, at ``size`` (every one defined at 752 x 480)."""
    f64 = torch.float64
    if kind in ("ds", "eucm", "ucm", "pinhole"):
        return reference_camera(kind, size)
    if kind == "kb4":
        return _t265_kb4(size)
    if kind == "radtan":  # EuRoC cam0's own sensor.yaml
        camera = RadTan(458.654, 457.296, 367.215, 248.375, -0.28340811, 0.07395907,
                        0.00019359, 1.76187114e-05, size=(752, 480), dtype=f64)  # fmt: skip
        return camera.resize(size)
    if kind == "ds-wide":  # a wider fisheye than EuRoC's: 125 degrees across
        return DS(
            250.0, 250.0, 380.0, 236.0, xi=-0.15, alpha=0.62, size=(752, 480), dtype=f64
        ).resize(size)
    if kind == "eucm-narrow":  # a long lens: 64 degrees across, little distortion
        return EUCM(
            600.0, 598.0, 370.0, 242.0, alpha=0.45, beta=0.9, size=(752, 480), dtype=f64
        ).resize(size)
    raise ValueError(f"unknown camera {kind!r}")


@dataclass(frozen=True)
class Scene:
    """What is rendered: the camera, the image size, the room and the motion."""

    camera: str
    size: tuple[int, int] = (752, 480)
    frames: int = 200
    seed: int = 0
    supersample: int = 2
    rotation: float = 0.035
    translation: float = 0.03
    blur: float = 0.0
    room: dict = field(default_factory=dict)  # Room.generate options besides the seed

    def key(self) -> str:
        text = json.dumps(dataclasses.asdict(self), sort_keys=True)
        digest = hashlib.sha1(text.encode()).hexdigest()[:10]
        width, height = self.size
        return f"{self.camera}_{width}x{height}_{self.frames}f_ss{self.supersample}_{digest}"

    def path(self) -> Path:
        return CACHE / f"{self.key()}.npz"


@dataclass(frozen=True)
class Row:
    """One line of the table: a scene, the noise added, the model calibrated, its group."""

    group: str
    label: str
    scene: Scene
    model: str = ""  # the scene's camera model when empty
    noise: float = 0.0

    @property
    def fitted_model(self) -> str:
        return self.model or self.scene.camera.split("-")[0]


def _rows() -> list[Row]:
    """The table's rows. Rendering is the slow part on a CPU (see the module's docstring), so
    the variations run at 192 x 128 and noise is added to cached frames where it can be."""
    rows = []
    for model in ("ds", "eucm", "ucm", "kb4"):
        rows.append(Row("main", f"{model} 752x480", Scene(model)))
    for model in ("ds", "eucm", "ucm", "kb4"):
        rows.append(Row("small", f"{model} 192x128", Scene(model, (192, 128), supersample=4)))
    noisy = 2 / 255
    for model in ("ds", "eucm", "ucm", "kb4"):
        scene = Scene(model, (192, 128), supersample=4)  # the small rows' frames, noise added
        rows.append(Row("noisy", f"{model} 192x128 noise 2/255", scene, noise=noisy))
    for model in ("ds",):
        scene = Scene(model, (192, 128), supersample=4, blur=0.4)
        rows.append(Row("noisy", f"{model} 192x128 noise 2/255 blur 0.4", scene, noise=noisy))
    rows.append(Row("noisy", "ds 752x480 noise 2/255", Scene("ds"), noise=noisy))
    other = (192, 128)

    def varied(label: str, kind: str, frames: int = 120, supersample: int = 2, **scene) -> Row:
        scene = Scene(kind, other, frames=frames, supersample=supersample, **scene)
        return Row("other", f"{label} 192x128", scene)

    rows.append(varied("ds-wide", "ds-wide", frames=150, supersample=3))
    for kind in ("eucm-narrow", "radtan", "pinhole"):
        rows.append(varied(kind, kind))
    rows.append(varied("ds coarse texture (0.2-2 c/m)", "ds", room={"lowest": 0.2, "highest": 2.0}))
    rows.append(varied("eucm fast (rot 0.06, trans 0.05)", "eucm", rotation=0.06, translation=0.05))
    rows.append(varied("ds room seed 1, far (trans 0.01)", "ds", seed=1, translation=0.01))
    for frames in (50, 100, 200, 500, 1000):
        # (one ray a pixel: these rows time the calibrator, rendering 1850 frames is the cost)
        scene = Scene("ds", (192, 128), frames=frames, supersample=1)
        rows.append(Row("cost", f"ds 192x128 {frames} frames", scene))
    return rows


ROWS = _rows()


# ------------------------------------------------------------------------------------------------
# the cache


def render(scene: Scene) -> dict:
    """Render ``scene`` (or read it from the cache): frames as uint16 in [0, 65535]."""
    path = scene.path()
    if path.exists():
        with np.load(path) as data:
            return {key: data[key] for key in data.files}
    camera = truth(scene.camera, scene.size)
    room = Room.generate(scene.seed, **scene.room)
    start = time.perf_counter()
    sequence = render_sequence(
        camera,
        scene.frames,
        scene.seed,
        supersample=scene.supersample,
        rotation=scene.rotation,
        translation=scene.translation,
        room=room,
        blur=scene.blur,
    )
    seconds = time.perf_counter() - start
    images = (sequence.images[:, 0].clamp(0, 1) * 65535).round().to(torch.int32).numpy()
    data = {
        "images": images.astype(np.uint16),
        "valid": sequence.valid[0, 0].numpy(),
        "poses": sequence.poses.numpy(),
        "params": camera.params.numpy(),
        "render_seconds": np.float64(seconds),
    }
    CACHE.mkdir(parents=True, exist_ok=True)
    temporary = path.with_suffix(".tmp.npz")
    np.savez_compressed(temporary, **data)
    os.replace(temporary, path)
    print(f"rendered {scene.key()}: {seconds:.0f} s ({seconds / scene.frames:.2f} s a frame)")
    return data


def frames_of(row: Row, data: dict) -> np.ndarray:
    """The row's frames as a camera delivers them: noise added, 8-bit."""
    images = torch.from_numpy(data["images"].astype(np.float32) / 65535)[:, None]
    if row.noise:
        valid = torch.from_numpy(data["valid"])[None, None]
        images = add_noise(images, row.noise, row.scene.seed, valid)
    return (images[:, 0] * 255).round().clamp(0, 255).to(torch.uint8).numpy()


def run_row(row: Row, threads: int = 1) -> dict:
    """Calibrate one row from its cached (or freshly rendered) frames."""
    from unicam.calib import CalibrationOptions, CalibrationRefused, calibrate, size_guess
    from unicam.convert import mapping_error
    from unicam.models import MODELS

    data = render(row.scene)
    frames = frames_of(row, data)
    camera = truth(row.scene.camera, row.scene.size)
    model = MODELS[row.fitted_model]
    start = float(mapping_error(camera, size_guess(model, camera.size)))
    options = CalibrationOptions(max_uncertainty=None, threads=threads)
    began, cpu = time.perf_counter(), time.process_time()
    try:
        result = calibrate(list(frames), model, options=options)
    except CalibrationRefused as error:
        return {"label": row.label, "group": row.group, "refused": str(error),
                "start_error": start, "seconds": time.perf_counter() - began}  # fmt: skip
    seconds = time.perf_counter() - began
    # one thread: the process's CPU time is what it would take on an idle core (the wall
    # time also counts the other work sharing the machine)
    cpu_seconds = time.process_time() - cpu
    report = result.report
    return {
        "label": row.label,
        "group": row.group,
        "model": model.name,
        "size": list(row.scene.size),
        "frames": row.scene.frames,
        "supersample": row.scene.supersample,
        "noise": row.noise,
        "blur": row.scene.blur,
        "start_error": start,
        "error": float(mapping_error(camera, result.camera)),
        "predicted": report.predicted_mapping_error,
        "reprojection_rms": report.reprojection_rms,
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,
        "timings": report.timings,
        "keyframes": report.keyframes,
        "tracks": report.tracks,
        "observations": report.observations,
        "truth": camera.params.tolist(),
        "params": result.camera.params.tolist(),
        "poorly_constrained": report.poorly_constrained,
        "set_by_prior": report.set_by_prior,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", nargs="*", help="groups or labels to run (default: all)")
    parser.add_argument("--render-only", action="store_true")
    parser.add_argument("--list", action="store_true")
    parser.add_argument(
        "--table-only", action="store_true", help="rewrite the table from calibrate.json"
    )
    args = parser.parse_args()
    rows = [r for r in ROWS if not args.rows or r.group in args.rows or r.label in args.rows]
    if args.table_only:
        OUT_MARKDOWN.write_text(markdown(json.loads(OUT_JSON.read_text())["rows"]))
        return
    if args.list:
        for row in rows:
            cached = "cached" if row.scene.path().exists() else "not rendered"
            print(f"{row.group:6} {row.label:45} {cached}")
        return
    for row in rows:
        render(row.scene)
    if args.render_only:
        return
    results = []
    for row in rows:
        result = run_row(row)
        results.append(result)
        print(_line(result), flush=True)
    previous = {}
    if OUT_JSON.exists():  # keep the rows not run this time
        previous = {r["label"]: r for r in json.loads(OUT_JSON.read_text())["rows"]}
    previous.update({r["label"]: r for r in results})
    ordered = [previous[r.label] for r in ROWS if r.label in previous]
    OUT_JSON.write_text(json.dumps({"machine": _machine(), "rows": ordered}, indent=1))
    table = markdown(ordered)
    OUT_MARKDOWN.parent.mkdir(parents=True, exist_ok=True)
    OUT_MARKDOWN.write_text(table)
    print()
    print(table)


#: the issue's targets: (mapping error, px; seconds) by group
TARGETS = {"main": (0.05, 120.0), "small": (0.1, None), "noisy": (0.2, None)}


def _line(result: dict) -> str:
    if "refused" in result:
        return f"{result['label']:45} REFUSED {result['refused']}"
    return (
        f"{result['label']:45} start {result['start_error']:8.2f} px  end {result['error']:7.4f} px"
        f"  predicted {result['predicted']:.4f}  {result['seconds']:6.1f} s"
        f"  kf {result['keyframes']} tracks {result['tracks']}"
    )


def _verdict(result: dict) -> str:
    target = TARGETS.get(result["group"])
    if target is None:
        return ""
    error, seconds = target
    if "refused" in result:
        return "missed (refused)"
    missed = []
    if result["error"] > error:
        missed.append(f"{result['error'] / error:.1f}x the error")
    if seconds is not None and result["seconds"] > seconds:
        missed.append(f"{result['seconds'] / seconds:.1f}x the time")
    return "met" if not missed else "missed: " + ", ".join(missed)


def markdown(results: list[dict]) -> str:
    """The table of ``results`` (rows of ``run_row``) as markdown."""
    lines = [
        "| group | sequence | frames | start (px) | mapping error (px) | predicted 1 sigma (px) "
        "| reprojection RMS (px) | keyframes | tracks | wall time (s) | CPU time (s) "
        "| CPU ms / frame | CPU ms / track | target |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        target = TARGETS.get(r["group"])
        goal = ""
        if target is not None:
            goal = f"<= {target[0]:g} px" + (f" in {target[1]:g} s" if target[1] else "")
            goal += f": {_verdict(r)}"
        if "refused" in r:
            lines.append(
                f"| {r['group']} | {r['label']} | | {r['start_error']:.2f} | refused: "
                f"{r['refused'][:60]} | | | | | {r['seconds']:.1f} | | | | {goal} |"
            )
            continue
        lines.append(
            f"| {r['group']} | {r['label']} | {r['frames']} | {r['start_error']:.2f} "
            f"| {r['error']:.4f} | {r['predicted']:.4f} | {r['reprojection_rms']:.3f} "
            f"| {r['keyframes']} | {r['tracks']} | {r['seconds']:.1f} | {_cpu(r, 1)} "
            f"| {_cpu(r, 1000 / r['frames'], '.0f')} | {_cpu(r, 1000 / r['tracks'])} "
            f"| {goal} |"
        )
    return "\n".join(lines) + "\n"


def _cpu(result: dict, factor: float, spec: str = ".1f") -> str:
    """The row's CPU time times ``factor`` (blank for rows measured before it was recorded)."""
    cpu = result.get("cpu_seconds")
    return "" if cpu is None else format(cpu * factor, spec)


def _machine() -> dict:
    return {
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
        "threads": 1,
        "note": "2 shared cores, other work running at the same time: times are noisy",
    }


if __name__ == "__main__":
    main()
