"""The mutations ``mutation/run.py`` plants, one at a time, and the tests each module answers to.

Each mutation is one plausible bug, written out in full: the file, the exact original snippet
(which must occur exactly once in that file, or the mutation is reported stale), its
replacement, and a line saying which mistake it stands for. They are declared by hand rather
than generated so that the list is reviewable, stays meaningful (a generated ``<`` -> ``<=`` on
a float comparison is mostly noise) and survives refactors: a snippet that moves stays found, a
snippet that is rewritten shows up as stale instead of silently vanishing.

``equivalent`` marks a mutation that no test can tell apart from the original, with the reason;
it is still run (a test that catches it proves the reason wrong) but left out of the score.

``TESTS`` maps each mutated file to the pytest arguments that are relevant to it, fastest and
most specific first (the run stops at the first failure). A mutation may name its own tests.
The module's own doctests count: its path is in the list.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Mutation:
    id: str
    file: str
    original: str
    replacement: str
    description: str
    tests: tuple[str, ...] = ()
    equivalent: str = ""


_MODEL_TESTS = (
    "tests/test_oracles.py",
    "tests/test_roundtrip.py",
    "tests/test_identities.py",
    "tests/test_camera.py",
    "tests/test_opencv_polynomial.py",
    "tests/test_gradients.py",
)

TESTS: dict[str, tuple[str, ...]] = {
    "unicam/models/pinhole.py": ("unicam/models/pinhole.py", *_MODEL_TESTS),
    "unicam/models/ucm.py": ("unicam/models/ucm.py", *_MODEL_TESTS),
    "unicam/models/eucm.py": ("unicam/models/eucm.py", *_MODEL_TESTS),
    "unicam/models/ds.py": ("unicam/models/ds.py", *_MODEL_TESTS),
    "unicam/models/kb4.py": ("unicam/models/kb4.py", *_MODEL_TESTS),
    "unicam/models/radtan.py": ("unicam/models/radtan.py", *_MODEL_TESTS),
    "unicam/models/cylindrical.py": (
        "unicam/models/cylindrical.py",
        "tests/test_panoramic.py",
        "tests/test_edges.py",
        "tests/test_rectify.py",
    ),
    "unicam/models/equirectangular.py": (
        "unicam/models/equirectangular.py",
        "tests/test_panoramic.py",
        "tests/test_edges.py",
        "tests/test_rectify.py",
    ),
    "unicam/base.py": (
        "unicam/base.py",
        "tests/test_oracles.py",
        "tests/test_errors.py",
        "tests/test_camera.py",
        "tests/test_batching.py",
        "tests/test_fast_paths.py",
        "tests/test_roundtrip.py",
        "tests/test_gradients.py",
    ),
    "unicam/rectify.py": ("unicam/rectify.py", "tests/test_rectify.py", "tests/test_oracles.py"),
    "unicam/convert.py": ("unicam/convert.py", "tests/test_oracles.py", "tests/test_convert.py"),
    "unicam/io.py": ("unicam/io.py", "tests/test_io.py", "tests/test_edges.py"),
    "unicam/cli.py": ("unicam/cli.py", "tests/test_edges.py", "tests/test_cli.py"),
    "unicam/warp.py": ("unicam/warp.py", "tests/test_oracles.py", "tests/test_warp.py"),
    "unicam/learn.py": ("unicam/learn.py", "tests/test_learn.py", "tests/test_edges.py"),
    "unicam/synthetic.py": (
        "unicam/synthetic.py",
        "tests/test_synthetic.py",
        "tests/test_edges.py",
        "tests/test_warp.py",
    ),
    "examples/selfcalib_euroc.py": ("tests/test_edges.py", "tests/test_trainer.py"),
}


M = Mutation

MUTATIONS: list[Mutation] = [
    # -- models: formulas and masks ------------------------------------------------------------
    M(
        "pinhole-unproject-norm",
        "unicam/models/pinhole.py",
        "inverse = torch.rsqrt(mx * mx + my * my + 1)",
        "inverse = torch.rsqrt(mx * mx + my * my + 1e-3)",
        "pinhole rays normalised with the wrong length (a lost z = 1 term)",
    ),
    M(
        "pinhole-mask-no-epsilon",
        "unicam/base.py",
        "return (z > squared.sqrt_().mul_(epsilon(x.dtype))) & nonzero",
        "return (z > 0) & nonzero",
        "pinhole domain z > 0 without the relative epsilon: 1/z overflows next to the plane",
    ),
    M(
        "ucm-mask-is-denominator",
        "unicam/models/ucm.py",
        "high = torch.maximum(alpha, complement).detach()",
        "high = alpha.detach()",
        "unified projection mask alpha (z + d) > 0 below alpha = 0.5 (too wide: all but straight back)",
    ),
    M(
        "ucm-mask-low-as-alpha",
        "unicam/models/ucm.py",
        "low = torch.minimum(alpha, complement).detach()",
        "low = complement.detach()",
        "unified projection mask (1 - alpha)(z + d) > 0 below alpha = 0.5 (too wide)",
    ),
    M(
        "ucm-unproject-basalt-radius",
        "unicam/models/ucm.py",
        "valid = root_arg > 0",
        "valid = 1 - (2 * alpha - 1) * r2 * (1 - alpha) ** 2 > 0",
        "unprojection domain tested on the (1 - alpha)-scaled radius, Basalt's loose test",
    ),
    M(
        "ucm-unproject-mz",
        "unicam/models/ucm.py",
        "return (1 - alpha * alpha * r2) / (alpha * root + 1 - alpha), valid",
        "return (1 - alpha * r2) / (alpha * root + 1 - alpha), valid",
        "unified mz with alpha r^2 where alpha^2 r^2 belongs",
    ),
    M(
        "ucm-project-norm-2d",
        "unicam/models/ucm.py",
        "d, nonzero = nonzero_sqrt(sum_of_squares(x, y, z), tiny(x.dtype))",
        "d, nonzero = nonzero_sqrt(sum_of_squares(x, y), tiny(x.dtype))",
        "UCM projection with d = |(x, y)| instead of |P|",
    ),
    M(
        "eucm-project-no-beta",
        "unicam/models/eucm.py",
        "(beta * sum_of_squares(x, y)).add_(z * z)",
        "(sum_of_squares(x, y)).add_(z * z)",
        "EUCM projection ignores beta (projects as UCM)",
    ),
    M(
        "eucm-unproject-no-beta",
        "unicam/models/eucm.py",
        "mz, valid = unified_mz(alpha, beta * r2)",
        "mz, valid = unified_mz(alpha, r2)",
        "EUCM unprojection ignores beta in mz and in its domain",
    ),
    M(
        "eucm-unproject-beta-in-norm",
        "unicam/models/eucm.py",
        "inverse = torch.rsqrt(r2 + mz * mz)",
        "inverse = torch.rsqrt(beta * r2 + mz * mz)",
        "EUCM ray normalised with beta r^2 (the ray is (mx, my, mz), unscaled)",
    ),
    M(
        "ds-unproject-no-s-positive",
        "unicam/models/ds.py",
        "valid = valid & (s > 0)",
        "valid = valid",
        "DS unprojection without its s > 0 condition (pixels that see nothing at xi = +-1)",
    ),
    M(
        "ds-unproject-root",
        "unicam/models/ds.py",
        "root_arg = mz * mz + (1 - xi * xi) * r2",
        "root_arg = mz * mz + (1 - xi) * r2",
        "DS unprojection's discriminant with 1 - xi for 1 - xi^2",
    ),
    M(
        "ds-unproject-shift-sign",
        "unicam/models/ds.py",
        "return s * mx, s * my, s * mz - xi, valid",
        "return s * mx, s * my, s * mz + xi, valid",
        "DS ray shifted the wrong way along z",
    ),
    M(
        "ds-project-k-sign",
        "unicam/models/ds.py",
        "k = (xi * d1).add_(z)",
        "k = (xi * d1).sub_(z).neg_()",
        "DS second sphere shifted by -xi (k = z - xi d1)",
    ),
    M(
        "kb4-mask-no-fold",
        "unicam/models/kb4.py",
        "valid = nonzero & (theta < theta_max)",
        "valid = nonzero",
        "KB4 projection valid past the fold of d(theta)",
    ),
    M(
        "kb4-poly-k4",
        "unicam/models/kb4.py",
        "return 1 + theta2 * (k1 + theta2 * (k2 + theta2 * (k3 + theta2 * k4)))",
        "return 1 + theta2 * (k1 + theta2 * (k2 + theta2 * (k3 + theta2 * k3)))",
        "KB4 polynomial with k3 in place of k4",
    ),
    M(
        "kb4-few-iterations",
        "unicam/models/kb4.py",
        "_iterations = 7",
        "_iterations = 1",
        "KB4 unprojection stops after one Newton step",
    ),
    M(
        "kb4-slope",
        "unicam/models/kb4.py",
        "return 1 + theta2 * (3 * k1 + theta2 * (5 * k2 + theta2 * (7 * k3 + theta2 * (9 * k4))))",
        "return 1 + theta2 * (2 * k1 + theta2 * (5 * k2 + theta2 * (7 * k3 + theta2 * (9 * k4))))",
        "KB4's d'(theta) with 2 k1 for 3 k1 (Newton's steps and the implicit gradient)",
    ),
    M(
        "radtan-distort-p2",
        "unicam/models/radtan.py",
        "mx = x * radial + 2 * p1 * xy + p2 * (s + 2 * xx)",
        "mx = x * radial + 2 * p1 * xy + p2 * (s + 2 * yy)",
        "RadTan tangential term p2 (r^2 + 2 y^2) where OpenCV has r^2 + 2 x^2",
    ),
    M(
        "radtan-flip-odd",
        "unicam/models/radtan.py",
        'odd_under_flip = {"x": ("p2",), "y": ("p1",)}',
        'odd_under_flip = {"x": ("p1",), "y": ("p2",)}',
        "RadTan's mirror flips the wrong tangential coefficient",
    ),
    M(
        "radtan-mask-no-disk",
        "unicam/models/radtan.py",
        "valid = forward & inside",
        "valid = forward",
        "RadTan projection valid outside the disk where the distortion is one-to-one",
    ),
    M(
        "cylindrical-unproject-range",
        "unicam/models/cylindrical.py",
        "valid = mx.abs() <= math.pi",
        "valid = mx.abs() <= 2 * math.pi",
        "cylinder unprojection accepts longitudes past +-pi",
    ),
    M(
        "equirect-latitude-range",
        "unicam/models/equirectangular.py",
        "valid = (mx.abs() <= math.pi) & (my.abs() <= math.pi / 2)",
        "valid = (mx.abs() <= math.pi) & (my.abs() <= math.pi)",
        "panorama unprojection accepts latitudes past the poles",
    ),
    # -- base.py: drivers, dtypes, checks, image-plane transforms --------------------------------
    M(
        "half-computed-in-half",
        "unicam/base.py",
        "compute = torch.float32 if out_dtype in _HALF_DTYPES else out_dtype",
        "compute = out_dtype",
        "float16 / bfloat16 inputs computed in half precision instead of float32",
    ),
    M(
        "dtype-not-promoted",
        "unicam/base.py",
        "out_dtype = torch.promote_types(self._params.dtype, inputs.dtype)",
        "out_dtype = inputs.dtype",
        "results in the input's dtype, not the promoted dtype of camera and input",
    ),
    M(
        "broadcast-shared-points",
        "unicam/base.py",
        "        if leading > len(batch):\n            sample_dims",
        "        if leading >= len(batch):\n            sample_dims",
        "(N, 3) points for a (B,) camera batch read as per-camera points, not a shared set",
    ),
    M(
        "bound-open-swapped",
        "unicam/base.py",
        "bad |= values <= self.low if self.low_open else values < self.low",
        "bad |= values < self.low if self.low_open else values <= self.low",
        "open and closed lower bounds swapped (beta = 0 accepted, alpha = 0 refused)",
    ),
    M(
        "bound-nan-accepted",
        "unicam/base.py",
        "bad = ~torch.isfinite(values)",
        "bad = torch.zeros_like(values, dtype=torch.bool)",
        "parameter checks let NaN and inf through",
    ),
    M(
        "scale-no-centre-offset",
        "unicam/base.py",
        "offsets = p.new_tensor([0.0, 0.0, 0.5 * (sx - 1), 0.5 * (sy - 1)])",
        "offsets = p.new_tensor([0.0, 0.0, 0.0, 0.0])",
        "resize with c' = s c instead of the pixel-centre rule s (c + 0.5) - 0.5",
    ),
    M(
        "flip-width-not-minus-one",
        "unicam/base.py",
        "offset = p.new_tensor([extent - 1.0 if i == index else 0.0 for i in range(p.shape[-1])])",
        "offset = p.new_tensor([extent - 0.0 if i == index else 0.0 for i in range(p.shape[-1])])",
        "horizontal flip with cx' = W - cx instead of W - 1 - cx",
    ),
    M(
        "crop-sign",
        "unicam/base.py",
        "torch.cat((p[..., :4] - shift, p[..., 4:]), -1), new)",
        "torch.cat((p[..., :4] + shift, p[..., 4:]), -1), new)",
        "crop moves the principal point the wrong way",
    ),
    M(
        "unproject-depth-no-forward",
        "unicam/base.py",
        "            forward = rays[..., 2] > epsilon(rays.dtype)\n            scale = safe_divide(depth, rays[..., 2], forward)",
        "            forward = rays[..., 2] > -1.0\n            scale = safe_divide(depth, rays[..., 2], forward)",
        "z-depth lifting accepts rays with no positive z",
    ),
    M(
        "project-depth-no-positive",
        "unicam/base.py",
        "valid = valid & (depth > 0)",
        "valid = valid",
        "z-depth of points behind the camera reported valid",
    ),
    M(
        "in-image-open-edge",
        "unicam/base.py",
        "return (u >= low) & (u <= width - 0.5 - margin)",
        "return (u >= low) & (u < width - 0.5 - margin)",
        "in_image excludes the right edge of the last pixel",
    ),
    M(
        "chunks-overwrite",
        "unicam/base.py",
        "        valid.narrow(at, start, length).copy_(mask)\n        start += length",
        "        valid.narrow(at, start, length).copy_(mask)\n        start += 0",
        "chunked evaluation writes every piece into the first slice",
    ),
    M(
        "pixels-grad-cx",
        "unicam/base.py",
        "grads[4 + i] = g.sum_to_size(ctx.shapes[i])",
        "grads[4 + i] = (0 * g).sum_to_size(ctx.shapes[i])",
        "no gradient reaches the principal point",
    ),
    # -- rectify ---------------------------------------------------------------------------------
    M(
        "rectify-no-source-image-test",
        "unicam/rectify.py",
        "        valid = valid & src.in_image(pixels)\n    pixels = torch.where",
        "        valid = valid\n    pixels = torch.where",
        "source_pixels marks rays that land outside the source image valid",
    ),
    M(
        "rectify-grid-align-corners",
        "unicam/rectify.py",
        "grid = (2 * pixels + 1) / pixels.new_tensor([width, height]) - 1",
        "grid = 2 * pixels / pixels.new_tensor([width - 1, height - 1]) - 1",
        "grid normalised for align_corners=True (W - 1) while sampled with align_corners=False",
    ),
    M(
        "rectify-rotation-transposed",
        "unicam/rectify.py",
        "x, y, z = (R[0, i] * x + R[1, i] * y + R[2, i] * z for i in range(3))",
        "x, y, z = (R[i, 0] * x + R[i, 1] * y + R[i, 2] * z for i in range(3))",
        "remap maps rotate destination rays by R instead of R^T",
    ),
    M(
        "pinhole-for-balance-reversed",
        "unicam/rectify.py",
        "focal = (1 - balance) * focal_inner + balance * focal_outer",
        "focal = balance * focal_inner + (1 - balance) * focal_outer",
        "pinhole_for's balance runs backwards",
    ),
    M(
        "pinhole-for-fov-full-width",
        "unicam/rectify.py",
        "focal = (width / 2) / math.tan(math.radians(fov) / 2)",
        "focal = width / math.tan(math.radians(fov) / 2)",
        "pinhole_for(fov=) uses the full width where the half width belongs",
    ),
    # -- convert ---------------------------------------------------------------------------------
    M(
        "fit-report-max-is-rms",
        "unicam/convert.py",
        "max=worst,",
        "max=rms,",
        "FitReport.max reports the RMS",
    ),
    M(
        "fit-report-rms-over-all",
        "unicam/convert.py",
        "count = fitted.sum(-1).clamp(min=1)",
        "count = keep.sum(-1).clamp(min=1)",
        "FitReport.rms divides by every source pixel, fitted or not",
    ),
    M(
        "fit-report-coverage-ignores-image",
        "unicam/convert.py",
        "covered = keep & ok & result.in_image(projected, size)",
        "covered = keep & ok",
        "FitReport.coverage counts rays the target projects outside the image",
    ),
    M(
        "fit-max-angle-degrees",
        "unicam/convert.py",
        "keep = keep & (rays[..., 2] >= math.cos(math.radians(max_angle)))",
        "keep = keep & (rays[..., 2] >= math.cos(max_angle))",
        "fit(max_angle=) takes degrees as radians",
    ),
    M(
        "mapping-error-no-rotation",
        "unicam/convert.py",
        "rotation = _align(rays_a, rays_b, both.to(torch.float64))",
        "rotation = torch.eye(3, dtype=torch.float64).expand(*rays_a.shape[:-2], 3, 3)",
        "mapping error without the aligning rotation",
    ),
    M(
        "embed-ds-pinhole-condition",
        "unicam/convert.py",
        '("ds", "pinhole"): (_zero([0, 1]), lambda e: e[..., :0]),',
        '("ds", "pinhole"): (_zero([0]), lambda e: e[..., :0]),',
        "DS embedded as a pinhole whenever xi = 0, whatever alpha",
    ),
    M(
        "to-omnidir-xi",
        "unicam/convert.py",
        "return K, alpha / (1 - alpha)",
        "return K, alpha / (1 + alpha)",
        "UCM to Mei with the wrong xi",
    ),
    # -- io ----------------------------------------------------------------------------------------
    M(
        "kalibr-omni-alpha",
        "unicam/io.py",
        '"alpha": xi / (1 + xi),',
        '"alpha": xi,',
        "Kalibr omni read with alpha = xi",
    ),
    M(
        "kalibr-ds-order",
        "unicam/io.py",
        '_Form("ds", ("xi", "alpha", "fu", "fv", "pu", "pv"), (), *_PLAIN)',
        '_Form("ds", ("alpha", "xi", "fu", "fv", "pu", "pv"), (), *_PLAIN)',
        "Kalibr DS intrinsics read in the wrong order",
    ),
    M(
        "kalibr-radtan-names",
        "unicam/io.py",
        '_RADTAN = _renamed({**_KALIBR_LINEAR, "r1": "p1", "r2": "p2"})',
        '_RADTAN = _renamed({**_KALIBR_LINEAR, "r1": "p2", "r2": "p1"})',
        "Kalibr radtan's r1, r2 swapped",
    ),
    M(
        "io-build-unchecked",
        "unicam/io.py",
        "cameras.append(camera.model.from_params(params, camera.size))",
        "cameras.append(camera.model.from_params(params, camera.size, check=False))",
        "a file with parameters out of bounds loads",
    ),
    M(
        "io-kalibr-drops-camera-metadata",
        "unicam/io.py",
        '                "a Kalibr camchain",\n            )\n            entry.update(metadata.cameras[index])',
        '                "a Kalibr camchain",\n            )',
        "the Kalibr writer drops each camera's own fields",
    ),
    M(
        "io-size-zero",
        "unicam/io.py",
        "if isinstance(item, bool) or not isinstance(item, int) or item <= 0:",
        "if isinstance(item, bool) or not isinstance(item, int) or item < 0:",
        "a resolution of 0 pixels passes the reader's check",
    ),
    M(
        "io-basalt-writer-order",
        "unicam/io.py",
        '    value0["intrinsics"] = intrinsics\n    value0["resolution"] = resolution',
        '    value0["resolution"] = resolution\n    value0["intrinsics"] = intrinsics',
        "Basalt files written with the fields in another order than Basalt's",
    ),
    # -- cli ---------------------------------------------------------------------------------------
    M(
        "cli-default-view-reversed",
        "unicam/cli.py",
        "if float(widest.fx) >= float(capped.fx):",
        "if float(widest.fx) <= float(capped.fx):",
        "the default rectification picks the wrong one of --balance 0 and --fov 90",
    ),
    M(
        "cli-size-limit",
        "unicam/cli.py",
        "if max(width, height) >= _MAX_SIDE:",
        "if max(width, height) > _MAX_SIDE:",
        "--size accepts 32767 pixels, which cv2.remap refuses",
    ),
    M(
        "cli-balance-one-refused",
        "unicam/cli.py",
        'type=_number(0, 1, what="a balance"),',
        'type=_number(0, 1, high_open=True, what="a balance"),',
        "--balance 1 refused",
    ),
    M(
        "cli-keeps-metadata-across-formats",
        "unicam/cli.py",
        "keep = metadata.format == args.format",
        "keep = True",
        "convert hands the input's metadata to a writer of another format",
    ),
    M(
        "cli-exit-status",
        "unicam/cli.py",
        '        print(f"unicam: error: {_one_line(error)}", file=sys.stderr)\n        return 2',
        '        print(f"unicam: error: {_one_line(error)}", file=sys.stderr)\n        return 1',
        "errors exit with status 1 instead of the documented 2",
    ),
    M(
        "cli-camera-index",
        "unicam/cli.py",
        "if index >= len(cameras):",
        "if index > len(cameras):",
        "--camera N with N cameras is not refused cleanly (an IndexError)",
    ),
    # -- warp --------------------------------------------------------------------------------------
    M(
        "warp-target-mask-range",
        "unicam/warp.py",
        "        valid = valid_target & positive",
        "        valid = positive",
        "the warp (range depth) ignores the target camera's validity mask",
    ),
    M(
        "warp-target-mask-z",
        "unicam/warp.py",
        "valid = valid_target & forward & positive",
        "valid = forward & positive",
        "the warp (z-depth) ignores the target camera's validity mask",
    ),
    M(
        "warp-normalise-w-minus-one",
        "unicam/warp.py",
        "scale_uv = projected.new_tensor([2.0 / size[0], 2.0 / size[1]])",
        "scale_uv = projected.new_tensor([2.0 / (size[0] - 1), 2.0 / (size[1] - 1)])",
        "grid normalised by W - 1 in one place and W in another",
    ),
    M(
        "warp-translation-sign",
        "unicam/warp.py",
        "moved = (R @ points[..., None])[..., 0] + t",
        "moved = (R @ points[..., None])[..., 0] - t",
        "the pose's translation applied the wrong way",
    ),
    M(
        "warp-target-size-for-source",
        "unicam/warp.py",
        "inside = source.in_image(projected, size)",
        "inside = source.in_image(projected, (width, height))",
        "the source image tested with the target image's size",
    ),
    M(
        "warp-min-depth-ignored",
        "unicam/warp.py",
        "positive = d > min_depth",
        "positive = d > 0",
        "depths at or below min_depth count as valid",
    ),
    # -- learn -------------------------------------------------------------------------------------
    M(
        "learn-interval-step",
        "unicam/learn.py",
        "step.append(4 * s / width)",
        "step.append(s / width)",
        "interval parameters move 4x slower than their declared step",
    ),
    M(
        "learn-no-clamp",
        "unicam/learn.py",
        "interval = low + (high - low) * torch.sigmoid(z.clamp(-15.0, 15.0))",
        "interval = low + (high - low) * torch.sigmoid(z)",
        "float32 sigmoid may round onto the bound of an open interval",
    ),
    M(
        "learn-flip-reversed",
        "unicam/learn.py",
        "params = torch.where(flip, flipped, params)",
        "params = torch.where(flip, params, flipped)",
        "CameraSet flips the intrinsics of the samples that were not mirrored",
    ),
    M(
        "learn-from-camera-no-resize",
        "unicam/learn.py",
        "        if camera.size is not None and camera.size != size:\n            camera = camera.resize(size)",
        "        if camera.size is not None and camera.size != size:\n            camera = camera.with_size(size)",
        "a prior of another size is relabelled instead of resized",
    ),
    M(
        "learn-freeze-noop",
        "unicam/learn.py",
        "self.raw.requires_grad_(False)",
        "self.raw.requires_grad_(True)",
        "freeze() does not stop the learning",
    ),
    # -- synthetic ---------------------------------------------------------------------------------
    M(
        "synthetic-no-wobble",
        "unicam/synthetic.py",
        "R = so3_exp(torch.stack((zero, yaw, zero), -1)) @ so3_exp(wobble)",
        "R = so3_exp(torch.stack((zero, yaw, zero), -1))",
        "the trajectory turns about the vertical axis only",
    ),
    M(
        "synthetic-subpixel-offset",
        "unicam/synthetic.py",
        "offsets = (torch.arange(supersample, dtype=dtype, device=device) + 0.5) / supersample - 0.5",
        "offsets = torch.arange(supersample, dtype=dtype, device=device) / supersample - 0.5",
        "supersamples offset by half a sub-pixel: every image shifted",
    ),
    M(
        "synthetic-boxes-behind",
        "unicam/synthetic.py",
        "hit = (near <= far) & (near > 0) & (near < distance)",
        "hit = (near <= far) & (near < distance)",
        "rays hit boxes behind the camera",
    ),
    M(
        "synthetic-depth-rotation",
        "unicam/synthetic.py",
        "distances.append(room.intersect(origin, flat_centre[start : start + _CHUNK] @ R.T)[0])",
        "distances.append(room.intersect(origin, flat_centre[start : start + _CHUNK] @ R)[0])",
        "depth cast along rays rotated by R^T instead of R",
    ),
    # -- the trainer: resume and flips --------------------------------------------------------------
    M(
        "trainer-resume-no-scheduler",
        "examples/selfcalib_euroc.py",
        '        scheduler.load_state_dict(state["scheduler"])\n',
        "",
        "--resume skips the learning-rate scheduler's state",
    ),
    M(
        "trainer-resume-no-optimiser",
        "examples/selfcalib_euroc.py",
        '        optimiser.load_state_dict(state["optimiser"])\n',
        "",
        "--resume skips the optimiser's state (Adam's moments)",
    ),
    M(
        "trainer-resume-unseeded-epoch",
        "examples/selfcalib_euroc.py",
        "        torch.manual_seed(args.seed * 100_003 + epoch)\n",
        "",
        "an epoch's random draws do not follow from (seed, epoch): resuming is not exact",
    ),
    M(
        "trainer-flip-keeps-intrinsics",
        "examples/selfcalib_euroc.py",
        "cameras = camera_set.batch([names[i] for i, _ in chosen], flip=flip)",
        "cameras = camera_set.batch([names[i] for i, _ in chosen])",
        "flipped images trained with unflipped intrinsics (the published code's defect)",
    ),
    M(
        "trainer-oracle-pose-unmirrored",
        "examples/selfcalib_euroc.py",
        "T = torch.where(flip.cpu()[:, None, None], M @ T @ M, T)",
        "T = T",
        "--oracle pose leaves the true poses of mirrored samples unmirrored",
    ),
    M(
        "trainer-depth-range",
        "examples/selfcalib_euroc.py",
        "return 1 / (low + (high - low) * disparity)",
        "return 1 / (high + (low - high) * disparity)",
        "disparity 1 maps to the far end of the depth range",
    ),
]
