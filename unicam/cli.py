"""The ``unicam`` command line: inspect, convert and rectify calibration files.

::

    unicam info CALIB [CALIB ...]
    unicam convert CALIB [--to MODEL] -o OUT [--format FORMAT] [--step N] [--max-angle DEG]
    unicam rectify CALIB -o MAPS.npz [--fov DEG | --balance B] [--size WxH] [--camera I]
    unicam undistort CALIB IMAGE -o OUT [--fov DEG | --balance B] [--size WxH] [--camera I]
    unicam calibrate FRAMES --model MODEL --out OUT [--format FORMAT] [...]

Installed as the ``unicam`` console script; ``python -m unicam`` is the same. ``CALIB`` is any
file ``unicam.io.load`` reads (``unicam.io.READS``), told apart by content; ``FORMAT`` any that
``unicam.io.save`` writes (``unicam.io.FORMATS``). The exit status is 0 on success and 2 on bad arguments or a file that
cannot be used, which print one line ``unicam: error: ...`` on stderr and no traceback.

This module imports only the standard library and unicam at import time; numpy is imported
where it is used and OpenCV (``undistort`` and ``calibrate`` need it) lazily, with an error that
says how to install it. ``calibrate`` refuses frames that do not determine the camera (too few,
static, textureless, without rotation, too uncertain a result) with exit status 2 and a line
naming the cause, and writes no calibration then; a result written but flagged as unreliable
(``CalibrationReport.reliable``) ends with a warning line.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

from . import __version__
from .io import FORMATS, TITLES
from .models import MODELS, get_model

__all__ = ["DEFAULT_MAX_FOV", "main", "parse_size"]

#: Without ``--fov`` or ``--balance``, rectification uses the widest pinhole with no black
#: border (``--balance 0``) but never wider than this many degrees horizontally: beyond that a
#: pinhole stretches the periphery and spends its pixels there (for a camera that sees 180
#: degrees, ``--balance 0`` has no useful limit at all).
DEFAULT_MAX_FOV = 90.0

# cv2.remap refuses maps with a side of SHRT_MAX or more.
_MAX_SIDE = 32767


class CommandError(Exception):
    """A problem with the command's input, reported as one line with exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and an exception ``main`` reports), not a
    usage block and an exit from inside the parser."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise CommandError(f"{message} (see '{self.prog} --help')")


# ------------------------------------------------------------------------------------------------
# argument types


def parse_size(text: str) -> tuple[int, int]:
    """Parse an image size written ``WIDTHxHEIGHT``, as ``--size`` takes it.

    Args:
        text: for example ``"640x480"`` (an upper-case ``X`` works too).

    Returns:
        ``(width, height)``.

    Raises:
        argparse.ArgumentTypeError: not two positive integers joined by ``x``, or a side of
            32767 pixels or more (OpenCV's remap refuses those).

    Example:
        >>> parse_size("640x480")
        (640, 480)
        >>> parse_size("640")
        Traceback (most recent call last):
        ...
        argparse.ArgumentTypeError: expected WIDTHxHEIGHT, two positive integers such as 640x480, got '640'
    """
    match = re.fullmatch(r"\s*([0-9]+)\s*[xX]\s*([0-9]+)\s*", text)
    if match is None or int(match[1]) == 0 or int(match[2]) == 0:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT, two positive integers such as 640x480, got {text!r}"
        )
    width, height = int(match[1]), int(match[2])
    if max(width, height) >= _MAX_SIDE:
        raise argparse.ArgumentTypeError(
            f"{width}x{height} is too large: each side must be below {_MAX_SIDE} pixels"
        )
    return width, height


def _number(
    low: float, high: float, *, low_open: bool = False, high_open: bool = False, what: str
) -> Callable[[str], float]:
    """An argparse type: a finite float in an interval."""
    left, right = "(" if low_open else "[", ")" if high_open else "]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        too_low = value <= low if low_open else value < low
        too_high = value >= high if high_open else value > high
        if not math.isfinite(value) or too_low or too_high:
            raise argparse.ArgumentTypeError(
                f"expected {what} in {left}{low:g}, {high:g}{right}, got {text!r}"
            )
        return value

    return parse


def _integer(low: int, what: str) -> Callable[[str], int]:
    """An argparse type: an integer ``>= low``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"expected {what}, an integer >= {low}, got {text!r}")
        return value

    return parse


# ------------------------------------------------------------------------------------------------
# shared helpers


def _load(path: str) -> tuple[list[Any], Any]:
    """The cameras of a calibration file (always a list) and its metadata."""
    from . import io

    try:
        cameras, metadata = io.load(path, with_metadata=True)
    except OSError as error:
        raise CommandError(f"cannot read {path}: {error.strerror or error}") from None
    return (list(cameras) if isinstance(cameras, list) else [cameras]), metadata


def _check_output(path: str) -> None:
    """Refuse an output path whose folder does not exist before doing the work."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise CommandError(f"cannot write {path}: the folder {folder} does not exist")
    if os.path.isdir(path):
        raise CommandError(f"cannot write {path}: it is a folder")


def _pick(cameras: list[Any], index: int, path: str) -> Any:
    if index >= len(cameras):
        count = len(cameras)
        holds = "1 camera (--camera 0)" if count == 1 else f"{count} cameras (0 to {count - 1})"
        raise CommandError(f"--camera {index}: {path} holds {holds}")
    return cameras[index]


def _size_text(size: tuple[int, int] | None) -> str:
    return "no image size" if size is None else f"{size[0]} x {size[1]}"


def _params_text(camera: Any, digits: str = ".6g") -> str:
    values = camera.params.detach().double().tolist()
    return " ".join(
        f"{name} {format(value, digits)}"
        for name, value in zip(camera.param_names, values, strict=True)
    )


def _fov_text(camera: Any, size: tuple[int, int] | None = None) -> str:
    if (size or camera.size) is None:
        return "unknown (the file gives no image size)"
    horizontal, vertical, diagonal = camera.fov(size).tolist()
    return f"horizontal {horizontal:.2f}, vertical {vertical:.2f}, diagonal {diagonal:.2f} degrees"


def _other_fields(fields: dict) -> str:
    return ", ".join(str(key) for key in fields)


def _cv2() -> Any:
    try:
        import cv2
    except ImportError:
        raise CommandError(
            "undistort reads and writes images with OpenCV, which is not installed: "
            "pip install opencv-python-headless"
        ) from None
    return cv2


def _destination(camera: Any, args: argparse.Namespace) -> tuple[Any, str]:
    """The pinhole to rectify ``camera`` to, from --fov / --balance / --size, and how it was
    chosen."""
    from .rectify import pinhole_for

    if camera.size is None:  # the source's own size: which rays fall inside its image
        raise CommandError(
            f"cam{args.camera} of {args.calib} has no image size, which rectification needs"
        )
    size = args.size or camera.size
    if args.fov is not None:
        return pinhole_for(camera, size, fov=args.fov), f"--fov {args.fov:g}"
    if args.balance is not None:
        return pinhole_for(camera, size, balance=args.balance), f"--balance {args.balance:g}"
    widest = pinhole_for(camera, size, balance=0.0)
    capped = pinhole_for(camera, size, fov=DEFAULT_MAX_FOV)
    if float(widest.fx) >= float(capped.fx):
        return widest, "default: the widest view with no black border, --balance 0"
    return capped, (
        f"default: --balance 0 would be wider than {DEFAULT_MAX_FOV:g} degrees, "
        f"so --fov {DEFAULT_MAX_FOV:g}"
    )


def _rectification(camera: Any, args: argparse.Namespace, out: Any) -> tuple[Any, Any, Any, Any]:
    """Choose the pinhole, compute the maps and print what was done."""
    from .rectify import remap_maps

    dst, how = _destination(camera, args)
    map_x, map_y, valid = remap_maps(camera, dst)
    fx, _, cx, cy = dst.params.double().tolist()[:4]
    print(
        f"source:        cam{args.camera} of {args.calib}: {type(camera).__name__}, "
        f"{_size_text(camera.size)}",
        file=out,
    )
    print(
        f"destination:   Pinhole, {_size_text(dst.size)}: fx = fy = {fx:.6g}, cx {cx:g}, cy {cy:g}"
        f" ({how})",
        file=out,
    )
    print(f"field of view: {_fov_text(dst)}", file=out)
    print(f"valid:         {100 * valid.mean():.1f} % of the destination pixels", file=out)
    return dst, map_x, map_y, valid


# ------------------------------------------------------------------------------------------------
# the commands


def _info(args: argparse.Namespace, out: Any) -> int:
    """Report every file given; a file that cannot be read gets its one error line (on stderr)
    and the others are still reported; the status is 2 if any failed."""
    failed = 0
    for number, path in enumerate(args.calib):
        try:
            cameras, metadata = _load(path)
        except (CommandError, ValueError, ImportError, OSError) as error:
            out.flush()
            print(f"unicam: error: {_one_line(error)}", file=sys.stderr, flush=True)
            failed += 1
            continue
        if number:
            print(file=out)
        _report(path, cameras, metadata, out)
    return 2 if failed else 0


def _report(path: str, cameras: list, metadata: Any, out: Any) -> None:
    count = f"{len(cameras)} camera{'s' if len(cameras) != 1 else ''}"
    print(f"{path}: {TITLES[metadata.format]} ({metadata.format}), {count}", file=out)
    if metadata.file:
        print(f"  other fields: {_other_fields(metadata.file)}", file=out)
    for index, camera in enumerate(cameras):
        print(
            f"cam{index}: {type(camera).__name__} ({camera.name}), {_size_text(camera.size)}",
            file=out,
        )
        width = max(len(name) for name in camera.param_names)
        for name, value in zip(camera.param_names, camera.params.double().tolist(), strict=True):
            print(f"  {name:<{width}}  {value!r}", file=out)
        print(f"  field of view: {_fov_text(camera)}", file=out)
        if metadata.cameras and metadata.cameras[index]:
            print(f"  other fields: {_other_fields(metadata.cameras[index])}", file=out)


def _convert(args: argparse.Namespace, out: Any) -> None:
    import torch

    from . import io
    from .convert import convert, embed

    _check_output(args.output)
    cameras, metadata = _load(args.calib)
    model = get_model(args.to) if args.to is not None else None
    for index, camera in enumerate(cameras):
        if model is not None and camera.size is None and embed(camera, model) is None:
            raise CommandError(
                f"cam{index} of {args.calib} has no image size, which a fit to "
                f"{model.__name__} needs (no exact conversion exists)"
            )
    keep = metadata.format == args.format
    kept = metadata if keep else None
    # Refuse what cannot be written before fitting (a fit takes seconds): the same save, with
    # neutral cameras of the target model (or the cameras themselves), into the null device.
    if model is not None:
        neutral = torch.tensor([1.0, 1.0, 0.0, 0.0, *model.default_extra()], dtype=torch.float64)
        targets = [model.from_params(neutral, camera.size) for camera in cameras]
    else:
        targets = cameras
    try:
        io.save(os.devnull, targets, args.format, metadata=kept)
    except ValueError as error:
        what = f"{model.__name__} cameras" if model is not None else f"the cameras of {args.calib}"
        raise CommandError(f"cannot write {what} as --format {args.format}: {error}") from None
    if model is None:
        results = cameras
        for index, camera in enumerate(cameras):
            print(f"cam{index}: {type(camera).__name__}, as it is", file=out)
        return _written(args, io, results, metadata, keep, out)
    options = {"step": args.step, "max_angle": args.max_angle}
    results = []
    for index, camera in enumerate(cameras):
        source = type(camera).__name__
        print(f"cam{index}: {source} -> {model.__name__}", file=out, flush=True)
        result, report = convert(camera, model, allow_fit=True, **options)
        # FitReport's own text for an exact embedding reads "over 0 pixels: rms 0 px, ...".
        print(
            f"  {'exact: the same pixel for every ray, no fit' if report.exact else report}",
            file=out,
        )
        print(f"  {model.__name__}: {_params_text(result)}", file=out, flush=True)
        results.append(result)
    _written(args, io, results, metadata, keep, out)


def _written(
    args: argparse.Namespace, io: Any, results: list, metadata: Any, keep: bool, out: Any
) -> None:
    kept = metadata if keep else None
    try:
        io.save(args.output, results, args.format, metadata=kept)
    except OSError as error:
        raise CommandError(f"cannot write {args.output}: {error.strerror or error}") from None
    count = f"{len(results)} camera{'s' if len(results) != 1 else ''}"
    print(f"wrote {args.output}: {TITLES[args.format]}, {count}", file=out)
    fields = list(
        dict.fromkeys([*metadata.file, *(k for entry in metadata.cameras for k in entry)])
    )
    if fields and not keep:
        why = (
            "euroc files are read only"
            if metadata.format == "euroc"
            else f"use --format {metadata.format} to keep them"
        )
        print(
            f"note: the {metadata.format} file's other fields ({', '.join(map(str, fields))}) "
            f"are not written: they are kept only in a file of the same format ({why})",
            file=out,
        )
    elif fields:
        print(f"kept the file's other fields: {', '.join(map(str, fields))}", file=out)


def _rectify(args: argparse.Namespace, out: Any) -> None:
    import numpy as np

    _check_output(args.output)
    cameras, _ = _load(args.calib)
    camera = _pick(cameras, args.camera, args.calib)
    dst, map_x, map_y, valid = _rectification(camera, args, out)
    try:
        with open(args.output, "wb") as file:  # np.savez on a name would append ".npz"
            np.savez(
                file,
                map_x=map_x,
                map_y=map_y,
                valid=valid,
                K=dst.K.detach().double().numpy(),
                size=np.array(dst.size, dtype=np.int64),
            )
    except OSError as error:
        raise CommandError(f"cannot write {args.output}: {error.strerror or error}") from None
    height, width = map_x.shape
    print(
        f"wrote {args.output}: map_x, map_y ({height} x {width} float32), valid, K, size; "
        'use cv2.remap(image, maps["map_x"], maps["map_y"], cv2.INTER_LINEAR)',
        file=out,
    )


def _undistort(args: argparse.Namespace, out: Any) -> None:
    cv2 = _cv2()
    _check_output(args.output)
    if not cv2.haveImageWriter(args.output):
        raise CommandError(
            f"cannot write {args.output}: OpenCV has no image writer for that file name "
            "(use an extension such as .png, .jpg or .tiff)"
        )
    if not os.path.isfile(args.image):
        raise CommandError(f"cannot read {args.image}: no such file")
    image = cv2.imread(args.image, cv2.IMREAD_UNCHANGED)
    if image is None:
        raise CommandError(f"cannot read {args.image}: not an image OpenCV can read")
    cameras, _ = _load(args.calib)
    camera = _pick(cameras, args.camera, args.calib)
    size = (image.shape[1], image.shape[0])
    if camera.size is None:
        camera = camera.with_size(size)
    elif camera.size != size:
        raise CommandError(
            f"{args.image} is {_size_text(size)} but cam{args.camera} of {args.calib} is "
            f"calibrated for {_size_text(camera.size)}"
        )
    _, map_x, map_y, _ = _rectification(camera, args, out)
    result = cv2.remap(
        image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
    )
    try:
        written = cv2.imwrite(args.output, result)
    except cv2.error as error:
        raise CommandError(f"cannot write {args.output}: {error}") from None
    if not written:
        raise CommandError(f"cannot write {args.output} (does its folder exist?)")
    print(f"wrote {args.output}: {_size_text((result.shape[1], result.shape[0]))}", file=out)


def _calibrate(args: argparse.Namespace, out: Any) -> None:
    import json
    import time

    from . import io

    try:
        from .calib import CalibrationOptions, CalibrationRefused, calibrate, figure, open_frames
    except ImportError as error:  # pragma: no cover - the package itself is pure Python
        raise CommandError(str(error)) from None
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise CommandError(f"cannot write to {args.out}: it is a file, not a folder")
    parent = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(parent):
        raise CommandError(f"cannot write to {args.out}: the folder {parent} does not exist")
    try:
        import cv2  # noqa: F401
    except ImportError:
        raise CommandError(
            "calibrate tracks points with OpenCV, which is not installed: pip install unicam[calib]"
        ) from None
    model = MODELS[args.model]
    # refuse a format that cannot hold the model before calibrating (minutes), as convert does
    import torch

    neutral = torch.tensor([1.0, 1.0, 0.0, 0.0, *model.default_extra()], dtype=torch.float64)
    try:
        io.save(os.devnull, model.from_params(neutral, (2, 2)), args.format)
    except ValueError as error:
        raise CommandError(
            f"cannot write a {model.__name__} camera as --format {args.format}: {error}"
        ) from None
    source = open_frames(args.frames, camera=args.camera, step=args.step, limit=args.max_frames)
    options = CalibrationOptions(max_uncertainty=args.max_uncertainty, threads=args.threads)
    print(
        f"calibrating {model.__name__} from {args.frames} ({source.kind}, "
        f"{len(source) or 'unknown number of'} frames)",
        file=out,
        flush=True,
    )
    log = (lambda text: None) if args.quiet else (lambda text: print(text, file=out, flush=True))
    os.makedirs(args.out, exist_ok=True)
    report_path = os.path.join(args.out, "report.json")
    started = time.perf_counter()
    try:
        result = calibrate(source, model, options=options, log=log)
    except CalibrationRefused as error:
        refused = {
            "refused": error.reason,
            "message": str(error),
            "frames": args.frames,
            "model": model.name,
            "seconds": time.perf_counter() - started,
        }
        with open(report_path, "w") as file:
            json.dump(refused, file, indent=2)
        raise
    name = "calibration.yaml" if args.format == "kalibr" else "calibration.json"
    calibration_path = os.path.join(args.out, name)
    try:
        io.save(calibration_path, result.camera, args.format)
        report = result.report.to_dict()
        report["frames_path"] = args.frames
        with open(report_path, "w") as file:
            json.dump(report, file, indent=2)
        picture = os.path.join(args.out, "tracks.png")
        if not args.no_picture:
            figure.save(result, picture)
    except OSError as error:
        raise CommandError(f"cannot write to {args.out}: {error.strerror or error}") from None
    if args.quiet:
        print(result.report.summary(), file=out)
    written = [calibration_path, report_path] + ([] if args.no_picture else [picture])
    print(f"wrote {', '.join(written)}", file=out)
    if not result.report.reliable:
        # written all the same (it may still be the best start there is), but said last
        print(
            "warning: the calibration is flagged as unreliable (report.json: reliable false): "
            + "; ".join(result.report.warnings),
            file=out,
        )


# ------------------------------------------------------------------------------------------------
# the parser


def _add_rectify_options(parser: argparse.ArgumentParser) -> None:
    view = parser.add_mutually_exclusive_group()
    view.add_argument(
        "--fov",
        type=_number(0, 180, low_open=True, high_open=True, what="a field of view in degrees"),
        metavar="DEG",
        help="horizontal field of view of the pinhole, in degrees (below 180)",
    )
    view.add_argument(
        "--balance",
        type=_number(0, 1, what="a balance"),
        metavar="B",
        help="0: the widest view with no black border; 1: keep every source pixel up to 80 "
        "degrees off axis; in between, interpolated (as OpenCV's fisheye balance). "
        f"Default without --fov or --balance: balance 0, but at most {DEFAULT_MAX_FOV:g} "
        "degrees horizontally",
    )
    parser.add_argument(
        "--size",
        type=parse_size,
        metavar="WxH",
        help="size of the rectified image, such as 640x480 (default: the camera's)",
    )
    parser.add_argument(
        "--camera",
        type=_integer(0, "a camera index"),
        default=0,
        metavar="I",
        help="which camera of a multi-camera file (default: 0)",
    )


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="unicam",
        description="Inspect, convert and rectify camera calibration files (Basalt JSON, "
        "Kalibr camchain YAML, EuRoC sensor.yaml, COLMAP cameras.txt/.bin, camodocal (VINS), "
        "ORB-SLAM3 settings, ROS camera_info, nerfstudio transforms.json, unicam JSON; the "
        "format is detected from the content), and calibrate a camera from a video.",
        epilog="Exit status: 0 on success, 2 on bad arguments or a file that cannot be used.",
    )
    parser.add_argument("--version", action="version", version=f"unicam {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    info = commands.add_parser(
        "info",
        help="show the cameras of calibration files",
        description="For each camera in each file: model, parameters by name, image size and "
        "field of view; and the file's format.",
    )
    info.add_argument("calib", nargs="+", metavar="CALIB", help="calibration file(s)")
    info.set_defaults(run=_info)

    models = sorted(MODELS)
    convert = commands.add_parser(
        "convert",
        help="convert the cameras of a file to another model or another format",
        description="Write the cameras of CALIB (any format unicam reads) as --format (any "
        "format unicam writes), refusing by name a camera the format cannot hold; with --to, "
        "convert every camera to MODEL first: exactly where an identity exists "
        "(Pinhole into UCM, UCM into EUCM or DS, ...), otherwise by a least-squares fit over a "
        "pixel grid, printing the fit report (RMS and max reprojection error, coverage, mapping "
        "error). The file's other fields (extrinsics, IMU, ...) are kept when --format is the "
        "input's format.",
    )
    convert.add_argument("calib", metavar="CALIB", help="calibration file")
    convert.add_argument(
        "--to",
        type=str.lower,
        choices=models,
        metavar="MODEL",
        help=f"the target model: {', '.join(models)} (default: each camera's own model, "
        "written as it is: a change of format only)",
    )
    convert.add_argument("-o", "--output", required=True, metavar="OUT", help="file to write")
    convert.add_argument(
        "--format",
        choices=FORMATS,
        default="unicam",
        help=f"format of OUT: {', '.join(FORMATS)} (default: unicam)",
    )
    convert.add_argument(
        "--step",
        type=_integer(1, "a grid step in pixels"),
        metavar="N",
        help="fit on every N-th pixel in x and y (default: a grid of about 50000 pixels; "
        "--step 8 is much faster and nearly as good)",
    )
    convert.add_argument(
        "--max-angle",
        type=_number(0, 180, low_open=True, what="an angle in degrees"),
        metavar="DEG",
        help="fit only pixels within DEG degrees of the optical axis",
    )
    convert.set_defaults(run=_convert)

    rectify = commands.add_parser(
        "rectify",
        help="write cv2.remap maps to a pinhole view",
        description="Compute maps that rectify images of a camera of CALIB to a pinhole "
        "camera, for cv2.remap; write them to an .npz file holding map_x and map_y (float32), "
        "valid (bool), and the pinhole's K (3 x 3) and size [width, height].",
    )
    rectify.add_argument("calib", metavar="CALIB", help="calibration file")
    rectify.add_argument("-o", "--output", required=True, metavar="MAPS", help=".npz to write")
    _add_rectify_options(rectify)
    rectify.set_defaults(run=_rectify)

    undistort = commands.add_parser(
        "undistort",
        help="rectify an image to a pinhole view",
        description="Read IMAGE (taken with a camera of CALIB), rectify it to a pinhole camera "
        "(bilinear, black border) and write OUT. Needs OpenCV "
        "(pip install opencv-python-headless).",
    )
    undistort.add_argument("calib", metavar="CALIB", help="calibration file")
    undistort.add_argument("image", metavar="IMAGE", help="image to rectify")
    undistort.add_argument("-o", "--output", required=True, metavar="OUT", help="image to write")
    _add_rectify_options(undistort)
    undistort.set_defaults(run=_undistort)

    calibrate = commands.add_parser(
        "calibrate",
        help="calibrate a camera from a video, with no target",
        description="Track corners through FRAMES (a EuRoC ASL folder, a folder of images or a "
        "video file), reconstruct the keyframes and adjust the camera's intrinsics with them, "
        "starting from the image size alone. Writes OUT/calibration.json (the camera at the "
        "frames' resolution; calibration.yaml with --format kalibr), OUT/report.json (the "
        "reprojection error, each parameter's standard deviation, the predicted mapping error, "
        "parameters the motion left poorly constrained, frames, keyframes and tracks used, the "
        "time taken) and OUT/tracks.png (the tracks and their residuals). Refuses, with exit "
        "status 2 and no calibration, frames that do not determine the camera: too few, static, "
        "too little texture, no rotation (pure or forward translation), or a result more "
        "uncertain than --max-uncertainty. A result it writes but cannot vouch for (too little "
        "parallax: the camera hardly translates; few keyframes reconstructed; few tracks; a "
        "predicted mapping error above 0.1 px) ends with a warning and report.json's reliable "
        "false, with the reasons in its warnings. Needs OpenCV (pip install unicam[calib]).",
    )
    calibrate.add_argument("frames", metavar="FRAMES", help="EuRoC folder, image folder or video")
    calibrate.add_argument(
        "--model",
        required=True,
        type=str.lower,
        choices=models,
        metavar="MODEL",
        help=f"the camera model: {', '.join(models)}",
    )
    calibrate.add_argument("--out", required=True, metavar="OUT", help="folder to write into")
    calibrate.add_argument(
        "--format", choices=FORMATS, default="unicam", help="format of the calibration file"
    )
    calibrate.add_argument(
        "--camera",
        default="cam0",
        metavar="NAME",
        help="the camera folder of a EuRoC dataset (default: cam0)",
    )
    calibrate.add_argument(
        "--step",
        type=_integer(1, "a frame step"),
        default=1,
        metavar="N",
        help="use every N-th frame (default: 1)",
    )
    calibrate.add_argument(
        "--max-frames",
        type=_integer(1, "a number of frames"),
        metavar="N",
        help="use at most N frames (default: all)",
    )
    calibrate.add_argument(
        "--max-uncertainty",
        type=_number(0, math.inf, low_open=True, high_open=True, what="pixels"),
        default=0.5,
        metavar="PX",
        help="refuse when the predicted mapping error (1 sigma) exceeds PX pixels (default 0.5)",
    )
    calibrate.add_argument(
        "--threads",
        type=_integer(1, "a number of threads"),
        default=1,
        metavar="N",
        help="torch threads (default 1: the work is many small operations)",
    )
    calibrate.add_argument("--no-picture", action="store_true", help="do not write tracks.png")
    calibrate.add_argument("--quiet", action="store_true", help="print only the result")
    calibrate.set_defaults(run=_calibrate)
    return parser


def _one_line(text: str) -> str:
    return " ".join(line.strip() for line in str(text).splitlines() if line.strip())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default: ``sys.argv[1:]``); return the exit status.

    Example:
        >>> import os, tempfile
        >>> text = '''{"value0": {"intrinsics": [{"camera_type": "ucm", "intrinsics":
        ...     {"fx": 235.4, "fy": 245.1, "cx": 186.5, "cy": 132.6, "alpha": 0.65}}],
        ...     "resolution": [[384, 256]]}}'''
        >>> with tempfile.TemporaryDirectory() as folder:  # doctest: +ELLIPSIS
        ...     path = os.path.join(folder, "calib.json")
        ...     with open(path, "w") as file:
        ...         _ = file.write(text)
        ...     status = main(["info", path])
        /.../calib.json: Basalt calibration JSON (basalt), 1 camera
        cam0: UCM (ucm), 384 x 256
          fx     235.4
          fy     245.1
          cx     186.5
          cy     132.6
          alpha  0.65
          field of view: horizontal 93.20, vertical 59.78, diagonal 110.70 degrees
        >>> status
        0
        >>> main(["info", "no-such-file.json"])
        2
    """
    out = sys.stdout
    try:
        args = _parser().parse_args(argv)
        status = args.run(args, out)
    except BrokenPipeError:  # unicam info ... | head: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except SystemExit as exit:  # --help and --version
        return exit.code if isinstance(exit.code, int) else 0
    except (CommandError, ValueError, ImportError, OSError) as error:
        # ValueError: unicam.io.CalibrationError (names the file and the field) and the
        # library's checks of its arguments; ImportError: PyYAML for a YAML file.
        print(f"unicam: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except RecursionError:  # a library check on something nested too deeply for Python
        print("unicam: error: input nested too deeply to be read", file=sys.stderr)
        return 2
    return status or 0
