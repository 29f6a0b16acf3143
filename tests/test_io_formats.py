"""The formats of issue 17 on real files: COLMAP, camodocal (VINS), ORB-SLAM3, ROS camera_info,
nerfstudio, and Kalibr camchains that OpenCV's FileStorage reads.

Every real file in tests/data/<format>/ (provenance there) is in ``EXPECTED``: it loads as the
models named, or is refused with the message named. Each camera loaded is projected against an
outside oracle that reads the file on its own: OpenCV's ``cv2.FileStorage`` (the reader of
VINS, ORB-SLAM3 and OpenVINS) or PyYAML / json, and OpenCV's projections (``cv2.projectPoints``,
``cv2.fisheye``, ``cv2.omnidir``); COLMAP's cameras against COLMAP's own projections
(oracle_projections.json, written by pycolmap). Round trips go through real files, and what
unicam writes for OpenCV-based tools is read back with ``cv2.FileStorage``.
"""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
import torch

import unicam
from models_spec import ARIA_SLAM_LEFT
from unicam import io

cv2 = pytest.importorskip("cv2")
yaml = pytest.importorskip("yaml")

DATA = Path(__file__).parent / "data"
F64 = torch.float64
COLMAP_ORACLE = json.loads((DATA / "colmap" / "oracle_projections.json").read_text())

# tolerance of a projection against an oracle, in pixels (float64 against float64)
TOLERANCE = 1e-9


# file -> the models it loads as, or (a regular expression of) the message it is refused with
EXPECTED = {
    "camodocal/LF-VIO__config__mindvision__mindvision.yaml": "model_type 'scaramuzza' is camodocal's, but not modelled",
    "camodocal/VINS-Fusion__config__A3_ptgrey__left.yaml": ("radtan",),
    "camodocal/VINS-Fusion__config__euroc__cam0_mei.yaml": ("mei",),
    "camodocal/VINS-Fusion__config__euroc__cam0_pinhole.yaml": ("radtan",),
    "camodocal/VINS-Fusion__config__euroc__cam1_mei.yaml": ("mei",),
    "camodocal/VINS-Fusion__config__euroc__cam1_pinhole.yaml": ("radtan",),
    "camodocal/VINS-Fusion__config__euroc__euroc_stereo_imu_config.yaml": r"cam0_calib: a VINS-Fusion configuration, which holds no camera itself but names its cameras' camodocal files \(cam0_calib: 'cam0_mei.yaml', cam1_calib: 'cam1_mei.yaml'",
    "camodocal/VINS-Fusion__config__kitti_odom__cam00-02.yaml": ("pinhole",),
    "camodocal/VINS-Fusion__config__kitti_odom__cam04-12.yaml": ("pinhole",),
    "camodocal/VINS-Fusion__config__kitti_raw__cam_09_30.yaml": ("pinhole",),
    "camodocal/VINS-Fusion__config__mynteye__left_mei.yaml": ("mei",),
    "camodocal/VINS-Fusion__config__mynteye__mynteye_stereo_imu_config.yaml": "a VINS-Fusion configuration",
    "camodocal/VINS-Fusion__config__mynteye__right_mei.yaml": ("mei",),
    "camodocal/VINS-Fusion__config__realsense_d435i__left.yaml": ("pinhole",),
    "camodocal/VINS-Fusion__config__simulation__cam0_mei.yaml": ("mei",),
    "camodocal/VINS-Fusion__config__vi_car__cam0_mei.yaml": ("mei",),
    "camodocal/VINS-Mono__config__3dm__3dm_config.yaml": ("mei",),
    "camodocal/VINS-Mono__config__black_box__black_box_config.yaml": ("mei",),
    "camodocal/VINS-Mono__config__cla__cla_config.yaml": ("kb4",),
    "camodocal/VINS-Mono__config__euroc__euroc_config.yaml": ("radtan",),
    "camodocal/VINS-Mono__config__realsense__realsense_fisheye_config.yaml": ("kb4",),
    "camodocal/VINS-Mono__config__tum__tum_config.yaml": ("kb4",),
    "camodocal/whyscience-VINS-Fusion__config__realsense_t265_MEI__fisheye1.yaml": ("mei",),
    "camodocal/whyscience-VINS-Fusion__config__realsense_t265_MEI__fisheye2.yaml": ("mei",),
    # model_type KANNALA_BRANDT with MEI's fields: camodocal itself would read zeros
    "camodocal/whyscience-VINS-Fusion__config__realsense_t265_fisheye__fisheye1.yaml": "projection_parameters: unexpected 'gamma1'",
    "orbslam3/ORB_SLAM3__Examples__Monocular-Inertial__EuRoC.yaml": ("radtan",),
    "orbslam3/ORB_SLAM3__Examples__Monocular-Inertial__TUM-VI.yaml": ("kb4",),
    "orbslam3/ORB_SLAM3__Examples__Monocular__EuRoC.yaml": ("radtan",),
    "orbslam3/ORB_SLAM3__Examples__Monocular__KITTI00-02.yaml": ("pinhole",),
    "orbslam3/ORB_SLAM3__Examples__Monocular__RealSense_D435i.yaml": ("pinhole",),
    "orbslam3/ORB_SLAM3__Examples__Monocular__RealSense_T265.yaml": ("kb4",),
    "orbslam3/ORB_SLAM3__Examples__Monocular__TUM-VI.yaml": ("kb4",),
    "orbslam3/ORB_SLAM3__Examples__Monocular__TUM1.yaml": ("opencv",),  # k3 = 1.163314
    "orbslam3/ORB_SLAM3__Examples__RGB-D__TUM1.yaml": ("opencv",),
    "orbslam3/ORB_SLAM3__Examples__Stereo-Inertial__EuRoC.yaml": ("radtan", "radtan"),
    "orbslam3/ORB_SLAM3__Examples__Stereo-Inertial__TUM-VI.yaml": ("kb4", "kb4"),
    "orbslam3/ORB_SLAM3__Examples__Stereo__EuRoC.yaml": ("radtan", "radtan"),
    "orbslam3/ORB_SLAM3__Examples__Stereo__KITTI00-02.yaml": ("pinhole",),  # Rectified
    "orbslam3/ORB_SLAM3__Examples__Stereo__RealSense_D435i.yaml": ("pinhole",),
    "orbslam3/ORB_SLAM3__Examples__Stereo__RealSense_T265.yaml": ("kb4", "kb4"),
    "orbslam3/ORB_SLAM3__Examples__Stereo__TUM-VI.yaml": ("kb4", "kb4"),
    "orbslam3/ORB_SLAM3__Examples_old__Monocular__EuRoC.yaml": ("radtan",),
    "orbslam3/ORB_SLAM3__Examples_old__Monocular__KITTI00-02.yaml": ("pinhole",),
    "orbslam3/ORB_SLAM3__Examples_old__Monocular__RealSense_T265.yaml": ("kb4",),
    "orbslam3/ORB_SLAM3__Examples_old__Monocular__TUM-VI.yaml": ("kb4",),
    "orbslam3/ORB_SLAM3__Examples_old__Monocular__TUM1.yaml": ("opencv",),
    "orbslam3/ORB_SLAM3__Examples_old__Stereo-Inertial__TUM-VI.yaml": ("kb4", "kb4"),
    "orbslam3/ORB_SLAM3__Examples_old__Stereo__EuRoC.yaml": ("pinhole",),  # the rectified Camera.*
    "orbslam3/ORB_SLAM3__Examples_old__Stereo__KITTI00-02.yaml": ("pinhole",),
    "orbslam3/ORB_SLAM3__Examples_old__Stereo__TUM-VI.yaml": ("kb4", "kb4"),
    "ros/image_common__camera_info_manager__tests__test_calibration.yaml": ("radtan",),
    "ros/rovio__cfg__euroc_cam0.yaml": ("radtan",),
    "ros/rovio__cfg__euroc_cam1.yaml": ("radtan",),
    "ros/rovio__cfg__p22021_equidist.yaml": ("kb4",),
    "kalibr/kalibr-wiki__Yaml-formats.md__2014__example-chain.yaml": ("mei", "mei"),
    "kalibr/kalibr-wiki__Yaml-formats.md__2018__example-chain.yaml": ("radtan", "mei"),
    "kalibr/open_vins__config__euroc_mav__kalibr_imucam_chain.yaml": ("radtan", "radtan"),
    "kalibr/open_vins__config__rs_t265__kalibr_imucam_chain.yaml": ("kb4", "kb4"),
    "kalibr/open_vins__config__tum_vi__kalibr_imucam_chain.yaml": ("kb4", "kb4"),
    "kalibr/whyscience-VINS-Fusion__config__realsense_t265_MEI__cameras_calibration-camchain.yaml": (
        "mei",
        "mei",
    ),
    "kalibr/whyscience-VINS-Fusion__config__realsense_t265_MEI__imu_cameras_calibration-camchain-imucam.yaml": (
        "mei",
        "mei",
    ),
    "nerfstudio/nerfstudio__tests__data__lego_test__transforms_train.json": "gives the focal length only with the image width 'w'",
    "nerfstudio/constructed_nerfstudio_docs_global_fisheye.json": ("kb4",),
    "nerfstudio/constructed_nerfstudio_docs_per_frame.json": ("radtan", "radtan"),
    "colmap/colmap__doc__format.rst__cameras.txt": ("pinhole", "pinhole", "radtan"),
    # the whole file or nothing: refused at its first camera unicam cannot read (COLMAP's
    # division model; the cameras before it load, test_colmap_written_by_colmap_against_colmap)
    "colmap/generated_cameras.txt": "model 'SIMPLE_DIVISION' is COLMAP's division model",
    "colmap/generated_cameras.bin": "model 'SIMPLE_DIVISION' is COLMAP's division model",
}
LOADED = {f: m for f, m in EXPECTED.items() if isinstance(m, tuple)}
REFUSED = {f: m for f, m in EXPECTED.items() if isinstance(m, str)}


def test_every_real_file_is_in_the_table():
    files = {
        str(p.relative_to(DATA))
        for folder in ("camodocal", "orbslam3", "ros", "kalibr", "nerfstudio", "colmap")
        for p in (DATA / folder).iterdir()
        if p.suffix in (".yaml", ".json", ".txt", ".bin") and p.name != "oracle_projections.json"
    }
    assert files == set(EXPECTED)


@pytest.mark.parametrize(("file", "models"), LOADED.items(), ids=list(LOADED))
def test_real_file_loads_and_projects_as_its_oracle(file, models):
    cameras = io.load(DATA / file)
    cameras = cameras if isinstance(cameras, list) else [cameras]
    assert [c.name for c in cameras] == list(models)
    oracles = independent_cameras(DATA / file)
    assert len(oracles) == len(cameras)
    for camera, (name, params, size) in zip(cameras, oracles, strict=True):
        assert camera.size == size and camera.dtype == F64
        worst = largest_difference(camera, name, params)
        assert worst < TOLERANCE, f"{file}: {worst} px from the oracle"


@pytest.mark.parametrize(("file", "message"), REFUSED.items(), ids=list(REFUSED))
def test_real_file_refused_by_name(file, message):
    with pytest.raises(io.CalibrationError) as info:
        io.load(DATA / file)
    assert str(info.value).startswith(f"{DATA / file}: ") and re.search(message, str(info.value))


# ------------------------------------------------------------------------------------------------
# the oracles: the file read on its own (cv2.FileStorage, PyYAML, json), projected by OpenCV


def _storage(path: Path):
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert storage.isOpened()
    return storage


def _real(node, key: str) -> float:
    value = node.getNode(key)
    assert not value.empty(), key
    return value.real()


def _seq(node) -> list[float]:
    return [node.at(i).real() for i in range(node.size())]


def independent_cameras(path: Path, folder: str | None = None) -> list[tuple[str, dict, tuple]]:
    """(model, unicam-named parameters, size) per camera of a file of the format ``folder``
    (default: the file's folder), read without unicam.io."""
    folder = folder or path.parent.name
    if folder == "camodocal":
        fs = _storage(path)
        kind = fs.getNode("model_type").string().upper()
        size = (int(_real(fs, "image_width")), int(_real(fs, "image_height")))
        proj, dist = fs.getNode("projection_parameters"), fs.getNode("distortion_parameters")
        if kind == "PINHOLE":
            params = {k: _real(proj, k) for k in ("fx", "fy", "cx", "cy")}
            params.update({k: _real(dist, k) for k in ("k1", "k2", "p1", "p2")})
            return [("radtan", params, size)]
        if kind == "KANNALA_BRANDT":
            params = dict(
                zip(
                    ("fx", "fy", "cx", "cy"),
                    (_real(proj, k) for k in ("mu", "mv", "u0", "v0")),
                    strict=True,
                )
            )
            params.update({f"k{i - 1}": _real(proj, f"k{i}") for i in range(2, 6)})
            return [("kb4", params, size)]
        names = ("gamma1", "gamma2", "u0", "v0")
        params = dict(zip(("fx", "fy", "cx", "cy"), (_real(proj, k) for k in names), strict=True))
        params["xi"] = _real(fs.getNode("mirror_parameters"), "xi")
        params.update({k: _real(dist, k) for k in ("k1", "k2", "p1", "p2")})
        return [("mei", params, size)]
    if folder == "orbslam3":
        fs = _storage(path)
        kind = fs.getNode("Camera.type").string()
        size = (int(_real(fs, "Camera.width")), int(_real(fs, "Camera.height")))
        first = "Camera" if fs.getNode("File.version").empty() else "Camera1"
        found = []
        for prefix in (first, "Camera2"):
            if fs.getNode(f"{prefix}.fx").empty():
                continue
            params = {k: _real(fs, f"{prefix}.{k}") for k in ("fx", "fy", "cx", "cy")}
            if kind == "KannalaBrandt8":
                params.update({f"k{i}": _real(fs, f"{prefix}.k{i}") for i in range(1, 5)})
                found.append(("kb4", params, size))
            elif kind == "PinHole":
                params.update({k: _real(fs, f"{prefix}.{k}") for k in ("k1", "k2", "p1", "p2")})
                k3 = fs.getNode(f"{prefix}.k3")
                params["k3"] = 0.0 if k3.empty() else k3.real()
                found.append(("opencv", params, size))
            else:
                found.append(("pinhole", params, size))
        return found
    if folder == "ros":
        doc = yaml.safe_load(path.read_text())
        k = doc["camera_matrix"]["data"]
        params = {"fx": k[0], "fy": k[4], "cx": k[2], "cy": k[5]}
        d = doc["distortion_coefficients"]["data"]
        names = (
            ("k1", "k2", "k3", "k4")
            if doc["distortion_model"] == "equidistant"
            else ("k1", "k2", "p1", "p2", "k3")
        )
        params.update(zip(names, map(float, d), strict=True))
        kind = "kb4" if doc["distortion_model"] == "equidistant" else "opencv"
        return [(kind, params, (doc["image_width"], doc["image_height"]))]
    if folder == "kalibr":
        text = path.read_text()
        if text.lstrip().startswith("%YAML:"):  # an OpenCV-read camchain (OpenVINS)
            fs = _storage(path)
            cams = [fs.getNode(f"cam{i}") for i in range(8) if not fs.getNode(f"cam{i}").empty()]
            entries = [
                {
                    "camera_model": c.getNode("camera_model").string(),
                    "distortion_model": c.getNode("distortion_model").string(),
                    "intrinsics": _seq(c.getNode("intrinsics")),
                    "distortion_coeffs": _seq(c.getNode("distortion_coeffs")),
                    "resolution": [int(v) for v in _seq(c.getNode("resolution"))],
                }
                for c in cams
            ]
        else:
            doc = yaml.safe_load(text)
            entries = [doc[f"cam{i}"] for i in range(8) if f"cam{i}" in doc]
        found = []
        for e in entries:
            i, d = list(map(float, e["intrinsics"])), list(map(float, e["distortion_coeffs"]))
            size = tuple(e["resolution"])
            if e["camera_model"] == "omni":
                params = dict(zip(("xi", "fx", "fy", "cx", "cy"), i, strict=True))
                params.update(zip(("k1", "k2", "p1", "p2"), d, strict=True))
                found.append(("mei", params, size))
                continue
            params = dict(zip(("fx", "fy", "cx", "cy"), i, strict=True))
            if e["distortion_model"] == "equidistant":
                params.update(zip(("k1", "k2", "k3", "k4"), d, strict=True))
                found.append(("kb4", params, size))
            else:
                params.update(zip(("k1", "k2", "p1", "p2"), d, strict=True))
                found.append(("opencv", params, size))
        return found
    if folder == "nerfstudio":
        doc = json.loads(path.read_text())
        frames = [f for f in doc.get("frames", []) if "fl_x" in f] or [doc]
        found = []
        for frame in frames:
            source = {**doc, **frame}
            # nerfstudio's pixel centres are at index + 0.5: subtract it to get OpenCV's
            params = {"fx": source["fl_x"], "fy": source["fl_y"]}
            params.update(cx=source["cx"] - 0.5, cy=source["cy"] - 0.5)
            if source.get("camera_model") == "OPENCV_FISHEYE":
                params.update({f"k{i}": source.get(f"k{i}", 0.0) for i in range(1, 5)})
                found.append(("kb4", params, (source["w"], source["h"])))
            else:
                params.update({k: source.get(k, 0.0) for k in ("k1", "k2", "p1", "p2", "k3")})
                found.append(("opencv", params, (source["w"], source["h"])))
        return found
    if folder == "colmap":
        found = []
        for line in path.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                _, model, w, h, *values = line.split()
                found.append(("colmap:" + model, list(map(float, values)), (int(w), int(h))))
        return found
    raise AssertionError(path)


def _directions(camera: unicam.CameraModel, n: int = 400) -> np.ndarray:
    """Unit rays through random pixels of the image (the camera's own unprojection, only to
    choose the points: what is compared is the forward projection), within 80 degrees."""
    rng = np.random.default_rng(0)
    width, height = camera.size
    pixels = rng.uniform((-0.5, -0.5), (width - 0.5, height - 0.5), (n, 2))
    rays, valid = camera.unproject(torch.from_numpy(pixels))
    rays = rays[valid & (rays[:, 2] > math.cos(math.radians(80)))].numpy()
    assert len(rays) > n // 2
    return rays


def opencv_project(name: str, p: dict, points: np.ndarray) -> np.ndarray:
    """OpenCV's projection of (N, 3) points by the model and parameters read from the file."""
    k = np.array([[p["fx"], 0, p["cx"]], [0, p["fy"], p["cy"]], [0, 0, 1]], dtype=np.float64)
    zero = np.zeros(3)
    if name == "pinhole":
        return opencv_project("opencv", {**p, "k1": 0, "k2": 0, "p1": 0, "p2": 0}, points)
    if name in ("radtan", "opencv"):
        d = np.array([p["k1"], p["k2"], p["p1"], p["p2"], p.get("k3", 0.0)], dtype=np.float64)
        return cv2.projectPoints(points, zero, zero, k, d)[0].reshape(-1, 2)
    if name == "kb4":
        d = np.array([p[f"k{i}"] for i in range(1, 5)], dtype=np.float64)
        return cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), zero, zero, k, d)[0].reshape(
            -1, 2
        )
    if name == "mei":
        d = np.array([p["k1"], p["k2"], p["p1"], p["p2"]], dtype=np.float64)
        return cv2.omnidir.projectPoints(points.reshape(1, -1, 3), zero, zero, k, p["xi"], d)[
            0
        ].reshape(-1, 2)
    raise AssertionError(name)


def largest_difference(camera: unicam.CameraModel, name: str, params) -> float:
    """The largest pixel distance between unicam's projection and the oracle's."""
    if name.startswith("colmap:"):
        return colmap_difference(camera, name[7:], params)
    points = _directions(camera)
    pixels, valid = camera.project(torch.from_numpy(points))
    assert valid.float().mean() > 0.9
    expected = opencv_project(name, params, points)
    return float(np.abs(pixels.numpy() - expected)[valid.numpy()].max())


def colmap_difference(camera: unicam.CameraModel, model: str, values: list[float]) -> float:
    """Against COLMAP's own projection of the camera with these parameters (oracle JSON)."""
    for entry in COLMAP_ORACLE["cameras"]:
        if entry["model"] == model and entry["params"] == values:
            break
    else:  # the doc's example cameras: COLMAP's PINHOLE formula, centres at 0.5
        f = values[:2] if model == "PINHOLE" else [values[0]] * 2
        c = values[2:4] if model == "PINHOLE" else values[1:3]
        points = _directions(camera)
        k = [*values[3:], 0.0][0] if model == "SIMPLE_RADIAL" else 0.0
        m = points[:, :2] / points[:, 2:]
        m = m * (1 + k * (m**2).sum(-1, keepdims=True))
        expected = m * f + c - 0.5
        pixels, valid = camera.project(torch.from_numpy(points))
        return float(np.abs(pixels.numpy() - expected)[valid.numpy()].max())
    projected = [e for e in entry["project"] if e["pixel"] is not None]
    points = torch.tensor([e["point"] for e in projected], dtype=F64)
    expected = torch.tensor([e["pixel"] for e in projected], dtype=F64) - 0.5
    pixels, valid = camera.project(points)
    # in front, and landing within the image grown by its size on each side (COLMAP projects
    # EuRoC's radtan at 88 degrees to 4e10 px, where float64 itself is 4e-6 px apart)
    width, height = camera.size
    near = (expected[:, 0].abs() < 2 * width) & (expected[:, 1].abs() < 2 * height)
    valid &= (points[:, 2] > 0) & near
    assert valid.sum() > 20
    worst = float((pixels - expected)[valid].abs().max())
    # and COLMAP's unprojection: the rays of pixels
    rayed = [e for e in entry["unproject"] if e["ray"] is not None]
    pixel = torch.tensor([e["pixel"] for e in rayed], dtype=F64) - 0.5
    rays = torch.tensor([e["ray"] for e in rayed], dtype=F64)
    mine, ok = camera.unproject(pixel)
    ok &= mine[:, 2] > 0  # COLMAP's rays are (x, y, 1): none past 90 degrees
    assert ok.sum() > 20
    rays = rays / rays.norm(dim=-1, keepdim=True)
    angle = float((mine - rays)[ok].norm(dim=-1).max())
    assert angle < 1e-9, angle
    return worst


# ------------------------------------------------------------------------------------------------
# COLMAP


def _colmap_subset(names: set[str]) -> tuple[str, bytes]:
    """The generated cameras.txt and .bin, with only the cameras of the given COLMAP models."""
    text = (DATA / "colmap" / "generated_cameras.txt").read_text().splitlines()
    lines = [line for line in text[3:] if line.split()[1] in names]
    header = text[:2] + [f"# Number of cameras: {len(lines)}"]
    raw = (DATA / "colmap" / "generated_cameras.bin").read_bytes()
    counts = {e["model_id"]: len(e["params"]) for e in COLMAP_ORACLE["cameras"]}
    ids = {e["model_id"] for e in COLMAP_ORACLE["cameras"] if e["model"] in names}
    records, offset = [], 8
    for _ in range(struct.unpack_from("<Q", raw)[0]):
        model_id = struct.unpack_from("<i", raw, offset + 4)[0]
        end = offset + 24 + 8 * counts[model_id]
        if model_id in ids:
            records.append(raw[offset:end])
        offset = end
    return "\n".join(header + lines) + "\n", struct.pack("<Q", len(records)) + b"".join(records)


# every COLMAP model unicam reads (all but the division models and the panorama)
READ_COLMAP = {
    "SIMPLE_PINHOLE",
    "PINHOLE",
    "SIMPLE_RADIAL",
    "RADIAL",
    "OPENCV",
    "OPENCV_FISHEYE",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "SIMPLE_FISHEYE",
    "FISHEYE",
    "EUCM",
    *("FULL_OPENCV", "FOV", "THIN_PRISM_FISHEYE", "RAD_TAN_THIN_PRISM_FISHEYE"),
}


def test_colmap_written_by_colmap_against_colmap(tmp_path):
    names = READ_COLMAP
    assert {c["model"] for c in COLMAP_ORACLE["cameras"]} - names == {
        "SIMPLE_DIVISION",
        "DIVISION",
        "EQUIRECTANGULAR",
    }
    text, raw = _colmap_subset(names)
    txt, binary = tmp_path / "cameras.txt", tmp_path / "cameras.bin"
    txt.write_text(text)
    binary.write_bytes(raw)
    from_text, meta_text = io.load(txt, with_metadata=True)
    from_binary, meta_binary = io.load(binary, with_metadata=True)
    assert meta_text.format == "colmap" and meta_binary.format == "colmap-bin"
    assert len(from_text) == len(names)
    worst = 0.0
    for a, b, (model, values, size) in zip(
        from_text, from_binary, independent_cameras(txt, "colmap"), strict=True
    ):
        assert type(a) is type(b) and torch.equal(a.params, b.params) and a.size == b.size == size
        worst = max(worst, colmap_difference(a, model[7:], values))
    assert worst < TOLERANCE, worst
    # saved again: the same text, the same bytes (COLMAP's %.17g, the ids and models kept)
    io.save(tmp_path / "again.txt", from_text, metadata=meta_text)
    io.save(tmp_path / "again.bin", from_binary, metadata=meta_binary)
    assert (tmp_path / "again.txt").read_text() == text
    assert (tmp_path / "again.bin").read_bytes() == raw


# Project Aria's left SLAM camera (projectaria_tools, data/gen1/mps_sample/trajectory/
# online_calibration.jsonl, its first record: "FisheyeRadTanThinPrism", Params f, cx, cy,
# k0..k5, p0, p1, s0..s3, 640 x 480) as a COLMAP RAD_TAN_THIN_PRISM_FISHEYE camera, written by
# hand from COLMAP's documented format (doc/format.rst; cameras.bin as COLMAP's
# WriteCamerasBinary lays it out): fx = fy = f, and cx, cy + 0.5 for COLMAP's pixel centres
# (Aria's, as unicam's, are at integers: its images span [-0.5, W - 0.5]).
ARIA_COLMAP_TXT = (
    "# Camera list with one line of data per camera:\n"
    "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
    "# Number of cameras: 1\n"
    "3 RAD_TAN_THIN_PRISM_FISHEYE 640 480 241.74642944335938 241.74642944335938 "
    "321.1287536621094 243.14068603515625 -0.02694184333086 0.103186674416065 "
    "-0.072545729577541 0.01231786981225 0.001513113966211 -0.000479895825264 "
    "0.001933769090101 0.001900697243399 -0.003100696252658 -0.000324406602885 "
    "-0.002613446209579 1.6337084161e-05\n"
)


def test_colmap_reads_arias_rad_tan_thin_prism_fisheye(tmp_path):
    """The cameras.txt line and the cameras.bin record of Aria's SLAM camera load as
    RadTanThinPrismFisheye with Aria's own numbers (exactly), project as COLMAP's formula
    (tests/test_real_world_oracles.py's transcription of models.h) to 1e-9 px, and come back
    from a save unchanged."""
    from test_real_world_oracles import colmap_rad_tan_thin_prism_fisheye

    fx, fy, cx, cy, *distortion = ARIA_SLAM_LEFT
    colmap_params = (fx, fy, cx + 0.5, cy + 0.5, *distortion)
    binary = struct.pack("<Q", 1) + struct.pack("<IiQQ", 3, 11, 640, 480)
    binary += struct.pack("<16d", *colmap_params)
    (tmp_path / "cameras.txt").write_text(ARIA_COLMAP_TXT)
    (tmp_path / "cameras.bin").write_bytes(binary)
    expected = ARIA_SLAM_LEFT
    points = torch.randn(2000, 3, dtype=F64, generator=torch.Generator().manual_seed(3))
    points[:, 2] = points[:, 2].abs() + 0.3
    for name in ("cameras.txt", "cameras.bin"):
        camera, meta = io.load(tmp_path / name, with_metadata=True)
        assert isinstance(camera, unicam.RadTanThinPrismFisheye) and camera.size == (640, 480)
        assert camera.params.tolist() == list(expected)
        pixels, valid = camera.project(points)
        colmap, _ = colmap_rad_tan_thin_prism_fisheye(colmap_params, points.numpy())
        assert valid.double().mean() > 0.9
        error = (pixels - torch.from_numpy(colmap - 0.5))[valid].abs().max()
        assert float(error) < 1e-9
        io.save(tmp_path / f"again-{name}", camera, metadata=meta)
        again = io.load(tmp_path / f"again-{name}")
        assert torch.equal(again.params, camera.params)
    assert (tmp_path / "again-cameras.bin").read_bytes() == binary


def test_colmap_round_trip_and_refusals(tmp_path):
    path = tmp_path / "cameras.txt"
    path.write_text(
        "# a comment\n\n1 SIMPLE_RADIAL 640 480 500 320.5 240.5 -0.1\n"
        "7 RADIAL_FISHEYE 512 512 190 256 256 0.01 0.002\n"
    )
    radial, fisheye = io.load(path)
    # one focal length for fx and fy; the centre of the top-left pixel moves from 0.5 to 0
    assert radial.params.tolist() == [500, 500, 320, 240, -0.1, 0, 0, 0]
    assert isinstance(fisheye, unicam.KB4)
    assert fisheye.params.tolist() == [190, 190, 255.5, 255.5, 0.01, 0.002, 0, 0]
    # a camera with fx != fy cannot be SIMPLE_RADIAL: the general form is written
    unequal = unicam.RadTan(500, 501, 320, 240, -0.1, 0, 0, 0, size=(640, 480), dtype=F64)
    _, meta = io.load(path, with_metadata=True)
    io.save(tmp_path / "out.txt", [unequal, fisheye], metadata=meta)
    assert (
        "1 OPENCV 640 480 500 501 320.5 240.5 -0.10000000000000001 0 0 0"
        in (tmp_path / "out.txt").read_text()
    )
    io.save(tmp_path / "out.bin", [unequal, fisheye], format="colmap-bin")
    back = io.load(tmp_path / "out.bin")
    assert torch.equal(back[0].params, unequal.params) and torch.equal(
        back[1].params, fisheye.params
    )
    with pytest.raises(ValueError, match="COLMAP cameras file cannot hold; COLMAP holds"):
        io.save(
            tmp_path / "x.txt",
            unicam.DS(300, 300, 320, 240, 0.1, 0.6, size=(640, 480)),
            format="colmap",
        )
    for bad, message in (
        (
            "1 SIMPLE_DIVISION 640 480 500 320 240 -0.2\n",
            "'SIMPLE_DIVISION' is COLMAP's division model, which no unicam model is; unicam reads PINHOLE",
        ),
        (
            "1 PINHOLE 640 480 500 500 320\n",
            r"line 1.params: expected 4 numbers \[fx, fy, cx, cy\]",
        ),
        ("1 PINHOLE 640 480 500 500 320 x\n", r"line 1.params\[3\]: expected a number, got 'x'"),
        ("1 PINHOLE 640 480 500 500 320 nan\n", r"line 1.params\[3\]: expected a finite number"),
        ("1 PINHOLE 0 480 500 500 320 240\n", "positive width and height"),
        ("1 EQUIRECTANGULAR 2048 1024 2048 1024\n", "'EQUIRECTANGULAR' is COLMAP's panorama"),
        ("1 DIVISION 640 480 500 505 320 240 -0.2\n", "'DIVISION' is COLMAP's division model"),
        # a name COLMAP does not have: refused by it, naming every model unicam reads
        (
            "1 MADE_UP_FISHEYE 640 480 500 320 240 -0.2\n",
            "model 'MADE_UP_FISHEYE' is unknown; unicam reads PINHOLE, SIMPLE_PINHOLE, .*"
            "THIN_PRISM_FISHEYE, RAD_TAN_THIN_PRISM_FISHEYE$",
        ),
        ("1 PINHOLE 640 480 -500 500 320 240\n", "fx must be > 0"),
        ("# only comments\n", None),
    ):
        path.write_text(bad)
        if message is None:
            with pytest.raises(io.CalibrationError):
                io.load(path)
            continue
        with pytest.raises(io.CalibrationError, match=message):
            io.load(path)
    # a truncated binary file, and bytes after its last camera: never half-loaded
    raw = (tmp_path / "out.bin").read_bytes()
    for broken, message in (
        (raw[:-3], "the file ends at byte"),
        (raw + b"\x00" * 8, "8 bytes after"),
    ):
        (tmp_path / "broken.bin").write_bytes(broken)
        with pytest.raises(io.CalibrationError, match=message):
            io.load(tmp_path / "broken.bin")


# ------------------------------------------------------------------------------------------------
# round trips of the real files, and OpenCV reading what unicam writes


def _loadable(folder: str):
    for file in LOADED:
        if file.startswith(folder + "/"):
            yield file


OPENCV_READ = ("camodocal", "orbslam3", "kalibr")


@pytest.mark.parametrize(
    "file",
    [
        f
        for folder in ("camodocal", "orbslam3", "ros", "kalibr", "nerfstudio")
        for f in _loadable(folder)
    ],
)
def test_real_file_saved_again_holds_the_same(tmp_path, file):
    cameras, metadata = io.load(DATA / file, with_metadata=True)
    out = tmp_path / Path(file).name
    io.save(out, cameras, metadata=metadata)
    again, kept = io.load(out, with_metadata=True)
    cameras = cameras if isinstance(cameras, list) else [cameras]
    again = again if isinstance(again, list) else [again]
    for a, b in zip(cameras, again, strict=True):
        assert type(a) is type(b) and torch.equal(a.params, b.params) and a.size == b.size
    if file.startswith("ros/"):  # the writer adds ROS's identity R and K's P where missing
        assert {k: v for k, v in kept.file.items() if k in metadata.file} == metadata.file
        assert set(kept.file) - set(metadata.file) <= {"rectification_matrix", "projection_matrix"}
    else:
        assert kept == metadata
    assert kept.directive == metadata.directive
    if file.split("/")[0] in OPENCV_READ:
        # OpenCV's reader (OpenVINS, VINS, ORB-SLAM3) reads the file unicam wrote, and the
        # cameras it finds there project as unicam's
        oracle = independent_cameras(out, file.split("/")[0])
        for camera, (name, params, size) in zip(again, oracle, strict=True):
            assert size == camera.size
            assert largest_difference(camera, name, params) < TOLERANCE


def test_kalibr_camchain_written_for_filestorage(tmp_path):
    """Kalibr's own layout (lists of matrix rows at the key's indentation) is refused by
    cv::FileStorage; unicam writes indented rows, which both PyYAML and FileStorage read,
    and keeps %YAML:1.0 when the camchain had it."""
    source = DATA / "kalibr" / "open_vins__config__euroc_mav__kalibr_imucam_chain.yaml"
    cameras, metadata = io.load(source, with_metadata=True)
    assert metadata.directive == "%YAML:1.0"
    io.save(tmp_path / "with.yaml", cameras, metadata=metadata)
    metadata.directive = None
    io.save(tmp_path / "without.yaml", cameras, metadata=metadata)
    assert (tmp_path / "with.yaml").read_text().startswith("%YAML:1.0\ncam0:\n")
    assert (
        yaml.safe_load((tmp_path / "without.yaml").read_text())["cam0"]["camera_model"] == "pinhole"
    )
    for name in ("with.yaml", "without.yaml"):
        fs = _storage(tmp_path / name)
        for index, camera in enumerate(cameras):
            node = fs.getNode(f"cam{index}")
            assert _seq(node.getNode("intrinsics")) == camera.params[:4].tolist()
            t = node.getNode("T_imu_cam")
            assert (
                t.size() == 4 and t.at(0).at(3).real() == metadata.cameras[index]["T_imu_cam"][0][3]
            )
    # a camchain of unicam's own example (from Kalibr's layout, no directive): FileStorage too
    text = (tmp_path / "without.yaml").read_text()
    assert "\n    - [" in text  # rows indented under their key


def test_orbslam3_written_is_read_by_filestorage(tmp_path):
    left = unicam.KB4(
        190.97847715128717,
        190.9733070521226,
        254.93170605935475,
        256.8974428996504,
        0.0034823894022493434,
        0.0007150348452162257,
        -0.0020532361418706202,
        0.00020293673591811182,
        size=(512, 512),
        dtype=F64,
    )
    right = left.flip()
    path = tmp_path / "settings.yaml"
    io.save(path, [left, right], format="orbslam3")
    fs = _storage(path)
    assert fs.getNode("File.version").string() == "1.0"
    assert fs.getNode("Camera.type").string() == "KannalaBrandt8"
    assert _real(fs, "Camera2.cx") == float(right.cx) and _real(fs, "Camera.width") == 512
    back = io.load(path)
    assert torch.equal(back[1].params, right.params)
    with pytest.raises(ValueError, match="one Camera.type and one image size"):
        io.save(path, [left, left.with_size((256, 256))], format="orbslam3")
    with pytest.raises(ValueError, match="a stereo pair, got 3"):
        io.save(path, [left] * 3, format="orbslam3")


def test_camodocal_layout_and_refusals(tmp_path):
    source = DATA / "camodocal" / "VINS-Mono__config__euroc__euroc_config.yaml"
    camera, metadata = io.load(source, with_metadata=True)
    assert "extrinsicRotation" in metadata.file and metadata.file["imu_topic"] == "/imu0"
    path = tmp_path / "cam.yaml"
    io.save(path, camera, metadata=metadata)
    text = path.read_text()
    assert text.startswith("%YAML:1.0\n---\n")
    # the camera where the file had it: after the topics, before the extrinsics
    assert (
        text.index("imu_topic")
        < text.index("model_type: PINHOLE")
        < text.index("extrinsicRotation")
    )
    assert "extrinsicRotation: !!opencv-matrix" in text
    fs = _storage(path)
    assert fs.getNode("extrinsicRotation").mat().shape == (3, 3)
    with pytest.raises(ValueError, match="holds one camera, got 2"):
        io.save(path, [camera, camera], format="camodocal")
    with pytest.raises(ValueError, match="cannot hold; camodocal holds pinhole, kb4, radtan"):
        io.save(path, unicam.UCM(300, 300, 320, 240, 0.6, size=(640, 480)), format="camodocal")
    pinhole = tmp_path / "pinhole.yaml"
    for change, message in (
        (
            lambda t: t.replace("   fx: 4.616e+02\n", ""),
            r"projection_parameters: missing 'fx' for PINHOLE",
        ),
        (
            lambda t: t.replace("image_width: 752", "image_width: 752.5"),
            "image_width: expected a positive integer",
        ),
        (
            lambda t: t.replace("model_type: PINHOLE", "model_type: OCAM"),
            "model_type 'OCAM' is unknown; unicam reads PINHOLE, KANNALA_BRANDT, MEI",
        ),
        (
            lambda t: t.replace("k1: -2.917e-01", "k1: [1]"),
            "distortion_parameters.k1: expected a number",
        ),
    ):
        pinhole.write_text(change(source.read_text()))
        with pytest.raises(io.CalibrationError, match=message) as info:
            io.load(pinhole)
        assert "(read as camodocal camera YAML: the file has 'model_type')" in str(info.value)


def test_ros_camera_info_layout_and_refusals(tmp_path):
    source = DATA / "ros" / "rovio__cfg__p22021_equidist.yaml"
    camera, metadata = io.load(source, with_metadata=True)
    assert isinstance(camera, unicam.KB4) and "rectification_matrix" in metadata.file
    path = tmp_path / "info.yaml"
    io.save(path, camera, metadata=metadata)
    doc = yaml.safe_load(path.read_text())
    assert list(doc)[:6] == [
        "image_width",
        "image_height",
        "camera_name",
        "camera_matrix",
        "distortion_model",
        "distortion_coefficients",
    ]
    assert doc["rectification_matrix"] == yaml.safe_load(source.read_text())["rectification_matrix"]
    # a camera with no metadata: K's projection and the identity rectification
    io.save(path, unicam.Pinhole(500, 500, 320, 240, size=(640, 480), dtype=F64), format="ros")
    doc = yaml.safe_load(path.read_text())
    assert (
        doc["distortion_model"] == "plumb_bob"
        and doc["distortion_coefficients"]["data"] == [0.0] * 5
    )
    assert doc["projection_matrix"]["data"] == [500, 0, 320, 0, 0, 500, 240, 0, 0, 0, 1, 0]
    text = source.read_text()
    for change, message in (
        (lambda t: t.replace("[470.3492376936415, 0.0,", "[470.3492376936415, 0.5,"), "no skew"),
        (
            lambda t: t.replace("distortion_model: equidistant", "distortion_model: fisheye"),
            "unknown distortion_model 'fisheye'; unicam reads plumb_bob, equidistant",
        ),
        (
            lambda t: t.replace(
                "  cols: 4\n  data:  [-0.0028217288073635748,", "  cols: 3\n  data:  ["
            ),
            r"distortion_coefficients.data: expected 4 numbers \[k1, k2, k3, k4\]",
        ),
    ):
        (tmp_path / "bad.yaml").write_text(change(text))
        with pytest.raises(io.CalibrationError, match=message):
            io.load(tmp_path / "bad.yaml")


def test_nerfstudio_global_and_per_frame(tmp_path):
    source = DATA / "nerfstudio" / "constructed_nerfstudio_docs_per_frame.json"
    cameras, metadata = io.load(source, with_metadata=True)
    assert [c.size for c in cameras] == [(3008, 2000), (1504, 1000)]
    assert cameras[0].cx.item() == 1503.5  # nerfstudio's 1504.0, the pixel centre at 0.5
    assert metadata.cameras[1]["file_path"] == "images/frame_00002.jpeg"
    # one camera, frames kept as the file's: the global layout
    fisheye, meta = io.load(
        DATA / "nerfstudio" / "constructed_nerfstudio_docs_global_fisheye.json", with_metadata=True
    )
    assert isinstance(fisheye, unicam.KB4) and meta.file["p1"] == -6.47e-5  # nerfstudio ignores it
    io.save(tmp_path / "t.json", fisheye, metadata=meta)
    doc = json.loads((tmp_path / "t.json").read_text())
    assert doc["camera_model"] == "OPENCV_FISHEYE" and doc["fl_x"] == 1072.0 and doc["cx"] == 1504.0
    # camera_angle_x with w: the focal length nerfstudio computes
    lego = json.loads(
        (
            DATA / "nerfstudio" / "nerfstudio__tests__data__lego_test__transforms_train.json"
        ).read_text()
    )
    lego.update(w=800, h=800)
    (tmp_path / "lego.json").write_text(json.dumps(lego))
    camera = io.load(tmp_path / "lego.json")
    assert camera.fx.item() == 0.5 * 800 / math.tan(0.5 * lego["camera_angle_x"])
    assert camera.cx.item() == 399.5
    for change, message in (
        (dict(k4=0.01), "nerfstudio's k4"),
        (dict(camera_model="VR180_L"), "camera_model 'VR180_L' is not one unicam reads"),
        (dict(w=800.5), "w: expected a positive integer"),
    ):
        (tmp_path / "bad.json").write_text(json.dumps({**lego, **change}))
        with pytest.raises(io.CalibrationError, match=message) as info:
            io.load(tmp_path / "bad.json")
        assert "read as nerfstudio transforms.json" in str(info.value)
    with pytest.raises(ValueError, match="one camera_model for all frames"):
        io.save(tmp_path / "x.json", [camera, fisheye.with_size((800, 800))], format="nerfstudio")


def test_detection_says_what_it_saw(tmp_path):
    # a ROS camera_info with a stray camera_model key is still ROS; a file with only
    # camera_model is taken for EuRoC, and its error says why
    path = tmp_path / "x.yaml"
    ros = (DATA / "ros" / "rovio__cfg__euroc_cam0.yaml").read_text()
    path.write_text(ros + "camera_model: pinhole\n")
    camera, metadata = io.load(path, with_metadata=True)
    assert metadata.format == "ros" and metadata.file["camera_model"] == "pinhole"
    path.write_text("camera_model: pinhole\nintrinsics: [1, 2]\n")
    with pytest.raises(
        io.CalibrationError, match=r"read as EuRoC sensor.yaml: the file has 'camera_model'"
    ):
        io.load(path)
    path.write_text("cam_model: Pinhole\ncam_fx: 1\n")
    with pytest.raises(
        io.CalibrationError, match="COLMAP|nerfstudio|ORB-SLAM3|camodocal|camera_info"
    ) as info:
        io.load(path)
    assert "found keys 'cam_model', 'cam_fx'" in str(info.value)


@pytest.mark.parametrize(
    "format", ["camodocal", "orbslam3", "ros", "nerfstudio", "colmap", "colmap-bin"]
)
def test_a_refused_save_leaves_the_file(tmp_path, format):
    path = tmp_path / "calib"
    path.write_text("keep")
    with pytest.raises(ValueError):
        io.save(path, unicam.DS(300, 300, 320, 240, 0.1, 0.6, size=(640, 480)), format=format)
    assert path.read_text() == "keep"
