"""The reference trainer, examples/selfcalib_euroc.py, imported as a module for the tests."""

from __future__ import annotations

import importlib.util
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def load_trainer():
    """A fresh import of examples/selfcalib_euroc.py (registered as ``selfcalib_euroc``)."""
    path = os.path.join(ROOT, "examples", "selfcalib_euroc.py")
    spec = importlib.util.spec_from_file_location("selfcalib_euroc", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("selfcalib_euroc", module)
    spec.loader.exec_module(module)
    return module
