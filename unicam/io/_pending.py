"""The file forms of models unicam does not have yet (issue 17: COLMAP's
RAD_TAN_THIN_PRISM_FISHEYE, Meta Aria's model).

Each entry is what the model's class will declare in ``files`` (its ``FileForm`` per format).
Until the model is registered (``unicam.MODELS``), a file that needs it is refused by the
model's name ("needs unicam model 'rad_tan_thin_prism_fisheye', not available"); once it is,
these forms are used as they are. When the model lands, move its tuple into its class
(``files = (...)``) and delete its entry here (tests/conftest.py's ``needs_model`` and
``pending_model`` markers gate the tests that depend on it).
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
