"""The mutation catalogue (mutation/catalogue.py) stays in step with the code it mutates.

The mutations themselves run in ``python3 dev.py mutate``, not here (minutes each); what the
suite checks, in milliseconds, is that every mutation is still live: its snippet occurs exactly
once in its file (a refactor that rewrites it makes the entry stale, and this test names it),
the mutated file still compiles (a syntax error would be "caught" by any test), and every test
path the catalogue maps a module to exists.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _catalogue():
    path = ROOT / "mutation" / "catalogue.py"
    spec = importlib.util.spec_from_file_location("mutation_catalogue", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


CATALOGUE = _catalogue()


def test_ids_are_unique_and_every_module_is_covered():
    ids = [m.id for m in CATALOGUE.MUTATIONS]
    assert len(ids) == len(set(ids))
    assert len(ids) >= 40
    files = {m.file for m in CATALOGUE.MUTATIONS}
    modules = {str(p.relative_to(ROOT)) for p in (ROOT / "unicam").rglob("*.py")}
    plumbing = {
        "unicam/__init__.py",
        "unicam/__main__.py",
        "unicam/models/__init__.py",
        "unicam/calib/__init__.py",
    }
    assert modules - plumbing <= files, f"modules without a mutation: {modules - plumbing - files}"


@pytest.mark.parametrize("mutation", CATALOGUE.MUTATIONS, ids=lambda m: m.id)
def test_mutation_is_live(mutation):
    source = (ROOT / mutation.file).read_text()
    count = source.count(mutation.original)
    assert count == 1, (
        f"{mutation.id}: its snippet occurs {count} times in {mutation.file}; update the entry "
        "in mutation/catalogue.py to the code as it now reads (or remove it)"
    )
    assert mutation.replacement != mutation.original
    compile(source.replace(mutation.original, mutation.replacement), mutation.file, "exec")
    tests = mutation.tests or CATALOGUE.TESTS[mutation.file]
    for path in (*mutation.first, *tests):
        file, _, name = path.partition("::")
        assert (ROOT / file).exists(), f"{mutation.id}: no {file}"
        assert not name or f"def {name}(" in (ROOT / file).read_text(), f"{mutation.id}: {path}"
