"""Rectification: OpenCV's own maps as the oracle, real cv2.remap, grid_sample, real data."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from unicam import DS, EUCM, UCM, Pinhole
from unicam.models.cylindrical import Cylindrical
from unicam.models.equirectangular import Equirectangular
from unicam.rectify import (
    INVALID,
    pinhole_for,
    remap_grid,
    remap_maps,
    source_pixels,
    undistort_image,
)

cv2 = pytest.importorskip("cv2")

DATA = Path(__file__).parent / "data" / "dscamera"
F64 = torch.float64
EUROC_DS = DS(349.7560023050409, 348.72454229977037, 365.89440762590149, 249.32995565708704,
              -0.2409573942178872, 0.566996899163044, size=(752, 480), dtype=F64)  # fmt: skip


def omnidir_maps(fx, fy, cx, cy, alpha, P, size, R, flags):
    K = np.array([[fx / (1 - alpha), 0, cx], [0, fy / (1 - alpha), cy], [0, 0, 1.0]])
    xi = np.array([[alpha / (1 - alpha)]])
    return cv2.omnidir.initUndistortRectifyMap(
        K, np.zeros((1, 4)), xi, R, P, size, cv2.CV_32FC1, flags
    )


@pytest.mark.parametrize(
    "rotation", [(0.0, 0.0, 0.0), (0.1, -0.2, 0.05)], ids=["identity", "rotated"]
)
@pytest.mark.parametrize("alpha", [0.3, 0.65])
def test_perspective_maps_equal_opencv_omnidir(alpha, rotation):
    fx, fy, cx, cy = 460.0, 459.0, 365.9, 249.3
    R, _ = cv2.Rodrigues(np.array(rotation))
    P = np.array([[300.0, 0, 375.5], [0, 310.0, 239.5], [0, 0, 1]])
    expected_x, expected_y = omnidir_maps(
        fx, fy, cx, cy, alpha, P, (752, 480), R, cv2.omnidir.RECTIFY_PERSPECTIVE
    )
    src = UCM(fx, fy, cx, cy, alpha, size=(752, 480), dtype=F64)
    map_x, map_y, valid = remap_maps(src, Pinhole(300.0, 310.0, 375.5, 239.5), size=(752, 480), R=R)
    assert map_x.dtype == np.float32 and map_x.shape == (480, 752) and valid.mean() > 0.5
    error = np.hypot(map_x - expected_x, map_y - expected_y)[valid]
    assert error.max() <= 1e-3  # float32 maps: a few ulp at coordinates below 1000
    # and every valid entry is inside the source image, every invalid one far outside
    assert (map_x[valid] >= -0.5).all() and (map_x[valid] <= 751.5).all()
    assert (map_x[~valid] == INVALID).all() and (map_y[~valid] == INVALID).all()


def test_cylindrical_maps_equal_opencv_omnidir():
    """OpenCV's cylinder has its axis along z and longitude 0 along x (the ray of (a, b) is
    (cos a, sin a, b)); unicam's stands upright (axis y, longitude 0 on the optical axis). The
    two differ by a fixed permutation M of the axes, which goes into the rotation."""
    fx, fy, cx, cy, alpha = 300.0, 300.0, 320.0, 240.0, 0.7
    P = np.array([[120.0, 0, 320.0], [0, 150.0, 120.0], [0, 0, 1]])
    R, _ = cv2.Rodrigues(np.array([0.02, 0.3, -0.1]))
    expected_x, expected_y = omnidir_maps(
        fx, fy, cx, cy, alpha, P, (640, 240), R, cv2.omnidir.RECTIFY_CYLINDRICAL
    )
    src = UCM(fx, fy, cx, cy, alpha, size=(640, 480), dtype=F64)
    M = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])  # unicam's cylinder axes in OpenCV's
    cylinder = Cylindrical(120.0, 150.0, 320.0, 120.0)
    map_x, map_y, valid = remap_maps(src, cylinder, size=(640, 240), R=M.T @ R)
    assert valid.mean() > 0.15
    error = np.hypot(map_x - expected_x, map_y - expected_y)[valid]
    assert error.max() <= 1e-3


def smooth_image(height, width, seed=0):
    """A band-limited test image: bilinear sampling of it is smooth, so samplers can be compared."""
    g = np.random.default_rng(seed)
    noise = g.random((height // 8 + 2, width // 8 + 2, 3)).astype(np.float32)
    image = cv2.resize(noise, (width, height), interpolation=cv2.INTER_CUBIC)
    return np.clip(cv2.GaussianBlur(image, (0, 0), 3) * 255, 0, 255).astype(np.float32)


def test_cv2_remap_and_grid_sample_render_the_same_image():
    src = EUROC_DS
    dst = pinhole_for(src, fov=100.0)
    image = smooth_image(480, 752)
    map_x, map_y, valid = remap_maps(src, dst)
    with_cv2 = cv2.remap(
        image, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
    )
    tensor = torch.from_numpy(image).permute(2, 0, 1)[None].to(F64)
    with_torch, torch_valid = undistort_image(tensor, src, dst)
    with_torch = with_torch[0].permute(1, 2, 0).numpy()
    assert np.array_equal(torch_valid[0].numpy(), valid)
    # cv2.remap quantises positions to 1/32 pixel; the images agree to that.
    difference = np.abs(with_cv2 - with_torch)[valid]
    assert difference.mean() < 0.05 and difference.max() < 1.0


def test_invalid_pixels_get_the_border_value():
    """A UCM seeing 209 degrees, rectified to a full panorama: the back of the sphere is
    invalid, cv2.remap fills it with the border value and nothing is sampled there."""
    src = UCM(150.0, 150.0, 319.5, 239.5, 0.8, size=(640, 480), dtype=F64)
    pano = Equirectangular.full((720, 360))
    map_x, map_y, valid = remap_maps(src, pano)
    assert 0.2 < valid.mean() < 0.8
    image = np.full((480, 640), 200, np.uint8)
    out = cv2.remap(
        image, map_x, map_y, cv2.INTER_CUBIC, borderMode=cv2.BORDER_CONSTANT, borderValue=7
    )
    assert (out[~valid] == 7).all()
    # away from the mask's edge every valid pixel sees the image (cubic reaches 2 pixels)
    inner = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert (out[inner] == 200).all()
    # the mask is the model's: rays beyond the UCM domain (104.5 degrees off axis) are out
    rays, _ = pano.unproject(
        torch.stack(
            torch.meshgrid(torch.arange(360.0), torch.arange(720.0), indexing="ij")[::-1], -1
        ).to(F64)
    )
    angle = torch.rad2deg(torch.acos(rays[..., 2])).numpy()
    assert not valid[angle > 104.5 + 0.2].any()


def render_lines(camera, size, spacing=0.25, sigma=0.006, supersample=2):
    """A plane z = 1 with dark vertical lines x = k spacing, rendered through ``camera``.

    Each line has a Gaussian profile across it (sigma in plane units, about 1.5 pixels here),
    a smooth function of the 3D point, so the image carries no staircase to bias centroids.
    """
    w, h = size
    offsets = (torch.arange(supersample, dtype=F64) + 0.5) / supersample - 0.5
    v, u = torch.meshgrid(torch.arange(h, dtype=F64), torch.arange(w, dtype=F64), indexing="ij")
    total = torch.zeros(h, w, dtype=F64)
    for dy in offsets:
        for dx in offsets:
            rays, valid = camera.unproject(torch.stack((u + dx, v + dy), -1))
            valid = valid & (rays[..., 2] > 0.2)
            x = rays[..., 0] / rays[..., 2].clamp(min=1e-9)
            distance = (x / spacing - torch.round(x / spacing)) * spacing
            darkness = torch.exp(-0.5 * (distance / sigma) ** 2)
            total += torch.where(valid, 1 - darkness, 1.0)
    return (total / supersample**2 * 255).numpy().astype(np.float32)


def line_residual(image, rows_or_cols, axis):
    """RMS distance of a dark stripe's centroids from their best straight line, in pixels."""
    residuals = []
    for position in rows_or_cols:
        profile = 255 - (
            image[:, position - 6 : position + 7]
            if axis == 1
            else image[position - 6 : position + 7, :].T
        )
        weight = profile.sum(1)
        keep = weight > 0.3 * weight.max()
        centroid = (profile * np.arange(-6, 7)).sum(1)[keep] / weight[keep]
        along = np.arange(len(weight))[keep]
        fit = np.polyfit(along, centroid, 1)
        residuals.append(centroid - np.polyval(fit, along))
    return float(np.sqrt(np.mean(np.concatenate(residuals) ** 2)))


def test_straight_lines_come_out_straight():
    src = EUCM(300.0, 300.0, 319.5, 239.5, 0.62, 1.1, size=(640, 480), dtype=F64)
    fisheye = render_lines(src, (640, 480))
    dst = Pinhole(240.0, 240.0, 319.5, 239.5, size=(640, 480))
    map_x, map_y, _ = remap_maps(src, dst)
    rectified = cv2.remap(
        fisheye, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=255
    )
    # the lines x/z = k 0.25 land in the pinhole at columns 319.5 + 240 k 0.25 = 319.5 + 60 k
    columns = [int(round(319.5 + 60 * k)) for k in (-3, -1, 1, 3)]
    straight = line_residual(rectified[60:420], columns, axis=1)
    assert straight < 0.05  # measured 0.014 px; a perfect pinhole rendering gives 1e-16
    # the same lines in the fisheye image itself are far from straight
    curved_columns = [
        int(round(float(src.project(torch.tensor([0.25 * k, 0.0, 1.0], dtype=F64))[0][0])))
        for k in (-3, 3)
    ]
    assert line_residual(fisheye[60:420], curved_columns, axis=1) > 1.0


def load_dscamera():
    values = json.loads((DATA / "calibration.json").read_text())["value0"]["intrinsics"][0][
        "intrinsics"
    ]
    names = ("fx", "fy", "cx", "cy", "xi", "alpha")
    return DS(*(values[n] for n in names), size=(640, 480), dtype=F64)


def psnr(a, b, mask):
    error = (a.astype(np.float64) - b.astype(np.float64))[mask]
    return 10 * math.log10(255.0**2 / np.mean(error**2))


def test_real_fisheye_photo_reproduces_the_published_perspective():
    """dscamera's rectification of its own photo to a 512 x 512 pinhole, f = 128, c = (256, 256)."""
    camera = load_dscamera()
    photo = cv2.imread(str(DATA / "sample.jpg"))
    published = cv2.imread(str(DATA / "perspective.jpg"))
    map_x, map_y, valid = remap_maps(camera, Pinhole(128.0, 128.0, 256.0, 256.0), size=(512, 512))
    ours = cv2.remap(photo, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    assert valid.mean() > 0.99
    assert psnr(ours, published, valid) >= 40.0
    # half a pixel off in the principal point is clearly worse: the test can tell
    map_x, map_y, valid = remap_maps(camera, Pinhole(128.0, 128.0, 255.5, 255.5), size=(512, 512))
    shifted = cv2.remap(photo, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    assert psnr(shifted, published, valid) < 35.0


def test_real_fisheye_photo_reproduces_the_published_panorama():
    """dscamera's 512 x 256 equirectangular image keeps only the front half (|lon| < 90 deg)."""
    camera = load_dscamera()
    photo = cv2.imread(str(DATA / "sample.jpg"))
    published = cv2.imread(str(DATA / "equirect.jpg"))
    map_x, map_y, valid = remap_maps(camera, Equirectangular.full((512, 256)))
    ours = cv2.remap(photo, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    longitude = -math.pi + (np.arange(512) + 0.5) * 2 * math.pi / 512
    front = np.broadcast_to(np.abs(longitude) < math.pi / 2 - 0.05, (256, 512))
    assert valid[front].mean() > 0.95
    assert psnr(ours, published, valid & front) >= 39.0
    # the lens sees past 180 degrees: unicam's panorama has content the published one cut
    assert valid[:, np.abs(longitude) > math.pi / 2 + 0.1].mean() > 0.2


def test_pinhole_for_a_field_of_view():
    dst = pinhole_for(EUROC_DS, fov=90.0)
    assert dst.size == (752, 480)
    assert dst.fov()[0].item() == pytest.approx(90.0, abs=1e-6)
    with pytest.raises(ValueError, match="fov must be in"):
        pinhole_for(EUROC_DS, fov=180.0)
    with pytest.raises(ValueError, match="exactly one of fov"):
        pinhole_for(EUROC_DS)


@pytest.mark.parametrize("balance", [0.0, 0.5, 1.0])
def test_pinhole_for_a_balance(balance):
    dst = pinhole_for(EUROC_DS, balance=balance)
    _, _, valid = remap_maps(EUROC_DS, dst)
    inner = pinhole_for(EUROC_DS, balance=0.0)
    outer = pinhole_for(EUROC_DS, balance=1.0)
    assert outer.fx < dst.fx + 1e-9 <= inner.fx + 2e-9
    if balance == 0.0:
        assert valid.all(), "balance 0 keeps no invalid pixel"
        # and it is the largest such view: 1% wider already shows some
        wider = Pinhole(dst.fx * 0.99, dst.fy * 0.99, dst.cx, dst.cy, size=dst.size)
        _, _, wider = remap_maps(EUROC_DS, wider)
        assert not wider.all()
    if balance == 1.0:
        # every source pixel (this lens stays within 80 degrees) lands inside the view
        u, v = np.meshgrid(np.arange(0, 752, 8.0), np.arange(0, 480, 8.0))
        rays, ok = EUROC_DS.unproject(torch.from_numpy(np.stack((u, v), -1)))
        pixels, seen = dst.project(rays)
        assert (seen & dst.in_image(pixels))[ok].all()


def test_grids_are_batched_and_differentiable():
    params = EUROC_DS.params.detach().clone().expand(2, 6).clone()
    params[1, 5] = 0.6
    params.requires_grad_(True)
    cameras = DS.from_params(params, size=(752, 480))
    dst = Pinhole(300.0, 300.0, 191.5, 127.5, size=(384, 256))
    images = (
        torch.from_numpy(smooth_image(480, 752)).permute(2, 0, 1).to(F64).expand(2, 3, 480, 752)
    )
    out, valid = undistort_image(images, cameras, dst)
    assert out.shape == (2, 3, 256, 384) and valid.shape == (2, 256, 384)
    for i in range(2):
        single, _ = undistort_image(images[i], cameras[i], dst)
        torch.testing.assert_close(out[i], single)
    out.sum().backward()
    assert torch.isfinite(params.grad).all() and params.grad[:, 5].abs().min() > 0
    grid, _ = remap_grid(cameras, dst)
    assert grid.shape == (2, 256, 384, 2)


def test_rotation_follows_opencv_meaning():
    """R takes source-frame rays to the destination frame: the source ray R^T r is sampled."""
    src = UCM(300.0, 300.0, 319.5, 239.5, 0.6, size=(640, 480), dtype=F64)
    dst = Pinhole(300.0, 300.0, 319.5, 239.5, size=(640, 480))
    R, _ = cv2.Rodrigues(np.array([0.0, 0.2, 0.0]))
    pixels, valid = source_pixels(src, dst, R=R)
    centre_ray = torch.from_numpy(R.T) @ torch.tensor([0.0, 0.0, 1.0], dtype=F64)
    expected, _ = src.project(centre_ray)
    # the destination's principal point (319.5, 239.5) sits between pixels: interpolate
    centre = pixels[239:241, 319:321].reshape(-1, 2).mean(0)
    torch.testing.assert_close(centre, expected, atol=0.05, rtol=0)
    with pytest.raises(ValueError, match="R must be a rotation matrix"):
        source_pixels(src, dst, R=np.eye(3) * 2)


@pytest.mark.isa  # a compiled kernel: dev.py test runs it again as AVX2 and scalar code
@pytest.mark.parametrize("sized", [True, False], ids=["src-size", "no-src-size"])
@pytest.mark.parametrize("turn", [0.0, 0.3])
def test_compiled_maps_equal_eager_maps(sized, turn):
    """The fused kernel reads the mask off map_x when the source has a size and computes it
    otherwise; both must agree with the float64 eager maps, rotated or not."""
    small = EUROC_DS.resize((188, 120))
    small = small if sized else small.with_size(None)
    view = Pinhole(75.0, 75.0, 93.5, 59.5, size=(188, 120))
    R = cv2.Rodrigues(np.array([0.1, turn, 0.0]))[0] if turn else None
    eager = remap_maps(small, view, R=R)
    fused = remap_maps(small, view, R=R, compile=True)
    assert fused[2].dtype == np.bool_ and (~eager[2]).any() == sized
    # The masks agree but where a float64 source pixel lies within float32 rounding (1e-3 px,
    # a hundred roundings of a coordinate of 200) of the image border, on either side.
    v, u = torch.meshgrid(torch.arange(120.0), torch.arange(188.0), indexing="ij")
    rays, _ = view.to(torch.float64).unproject(torch.stack((u, v), -1).double())
    if R is not None:
        rays = rays @ torch.from_numpy(R)  # R^T r for every ray r
    pixels, _ = small.to(torch.float64).project(rays)
    border = torch.stack((pixels + 0.5, torch.tensor([187.5, 119.5]) - pixels), -1)
    near = (border.abs() < 1e-3).any(-1).any(-1).numpy() & sized
    assert not (eager[2] != fused[2])[~near].any()
    np.testing.assert_allclose(fused[0], eager[0], atol=1e-3)  # float32 kernel
    np.testing.assert_allclose(fused[1], eager[1], atol=1e-3)


def test_pinhole_for_a_lens_past_180_degrees_stays_within_max_angle():
    """The dscamera lens sees every ray a pinhole could: balance 0 must not collapse to a
    zero focal length, and balance 1 (all within 80 degrees) is the wider of the two."""
    lens = load_dscamera()
    inner = pinhole_for(lens, balance=0.0)
    outer = pinhole_for(lens, balance=1.0)
    corner = math.degrees(math.atan(math.hypot(320, 240) / float(inner.fx)))
    assert corner == pytest.approx(80.0, abs=1e-6)
    assert float(outer.fx) < float(inner.fx)
    _, _, valid = remap_maps(lens, inner)
    assert valid.all()
