"""The learnable intrinsics: one camera per sequence, from the image size or a prior."""

from __future__ import annotations

import unicam.io
from unicam import MODELS, CameraModel
from unicam.learn import CameraSet, LearnableCamera


def build_cameras(args, sequences, starts: dict[str, CameraModel] | None = None) -> CameraSet:
    """One learnable camera per sequence: ``starts[name]`` (the geometric calibration at the
    sequence's original size) where given, else the ``--init`` file, else the size guess."""
    model = MODELS[args.model]
    starts = starts or {}
    prior = None
    if args.init not in (None, "geometry", "size"):
        prior = unicam.io.load(args.init)
        prior = prior[0] if isinstance(prior, list) else prior
        if type(prior) is not model:
            raise SystemExit(f"--init holds a {prior.name} camera but --model is {args.model}")
    # One raw unit moves a focal length by 100 px at 384 x 256 (the paper's setting) and
    # proportionally less on smaller images, so --lr-intrinsics means the same at any size.
    scale = 100.0 * sum(args.size) / 640
    cameras = {}
    for sequence in sequences:
        if sequence.name in starts:
            camera = LearnableCamera.from_camera(starts[sequence.name], args.size, scale=scale)
        elif prior is not None:
            camera = LearnableCamera.from_camera(
                prior.resize(sequence.size), args.size, scale=scale
            )
        else:
            # The size-based guess (fx = fy = (W + H) / 2, c at the centre) belongs where the
            # pixels are square, the original frames, and is then resized to the training size.
            # Made at the training size it would assume square pixels there, and start fy / fx
            # wrong by the resize's aspect change (1.17 for 752 x 480 -> 128 x 96), a direction
            # the joint training hardly corrects.
            square = sequence.square_size or sequence.size
            if args.square_at_training_size:
                square = args.size
            guess = LearnableCamera.from_size(model, square).camera()
            camera = LearnableCamera.from_camera(guess, args.size, scale=scale)  # resizes
        if args.init_alpha is not None and "alpha" in model.param_names:
            values = camera.camera().params.clone()
            values[model.param_names.index("alpha")] = args.init_alpha
            camera = LearnableCamera(model, args.size, values, scale=scale)
        cameras[sequence.name] = camera
    return CameraSet(cameras)


def original(camera_set: CameraSet, sequences) -> dict[str, CameraModel]:
    """Each sequence's learned camera at the sequence's original resolution (float64)."""
    return {s.name: camera_set[s.name].camera(s.size) for s in sequences}
