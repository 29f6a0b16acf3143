"""PENDING: the file forms of the models that are being added on their own branch (issue 17).

Each entry is what the model's class will declare in ``files`` (its ``FileForm`` per format).
Until a model is registered (``unicam.MODELS``), a file that needs it is refused by the model's
name ("needs unicam model 'mei', not available"); once it is, these forms are used as they are.
When the models merge, move each model's tuple into its class (``files = (...)``) and delete
its entry here; ``tests/conftest.py``'s ``needs_model`` gate goes with the last one.

The forms of a key shared with a registered model come after the registered one (the
narrower, whose ``fixed`` values a file must have): ORB-SLAM3's PinHole with ``k3`` 0 is
RadTan, with any other ``k3`` the OpenCV model.
"""

from __future__ import annotations

from ..base import FileForm

_ZERO = 0.0
_FOCAL = ("fx", "fy", "cx", "cy")

PENDING: dict[str, tuple[FileForm, ...]] = {
    # fx, fy, cx, cy, k0..k5, p0, p1, s0..s3 (COLMAP's order)
    "rad_tan_thin_prism_fisheye": (
        FileForm(
            "colmap",
            ("RAD_TAN_THIN_PRISM_FISHEYE",),
            (*_FOCAL, *(f"k{i}" for i in range(6)), "p0", "p1", "s0", "s1", "s2", "s3"),
        ),
    ),
}
