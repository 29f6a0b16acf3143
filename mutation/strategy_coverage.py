#!/usr/bin/env python3
"""How often the suite's hypothesis strategies reach the interesting parameter regions.

Draws each model's parameters exactly as the generic tests do (``data.draw(spec.extra())``
inside ``@given(data, linear_params, seeds)``, under the suite's default profile: 60
derandomised examples) and counts the draws that land on the regions where the models change
character: xi = +-1 and xi = 0 (DS is UCM there), alpha = 0, near 0.5 and near 1, alpha > 0.5,
beta at the ends of its range, the polynomial models at zero distortion and at the ends.

    .venv/bin/python mutation/strategy_coverage.py                          # tests/models_spec.py
    .venv/bin/python mutation/strategy_coverage.py --spec /tmp/old_models_spec.py   # another one

The second form compares an older strategy file (``git show REV:tests/models_spec.py``).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from collections import defaultdict
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent


def load_spec(path: Path):
    sys.path.insert(0, str(ROOT / "tests"))
    module_spec = importlib.util.spec_from_file_location("models_spec_under_count", path)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_spec.name] = module  # dataclasses look their module up
    module_spec.loader.exec_module(module)
    return module


def draws(module, spec, identity: int) -> list[tuple[float, ...]]:
    """The 60 draws of one test. With derandomize the examples follow from the test's identity
    (its source and, for a parametrised test, its parameters), so each identity draws anew."""
    seen: list[tuple[float, ...]] = []

    def collect(data, linear, seed):
        seen.append(tuple(data.draw(spec.extra(), label="extra")))

    collect._hypothesis_internal_add_digest = f"{spec.name}-{identity}".encode()
    test = given(data=st.data(), linear=module.linear_params, seed=st.integers(0, 2**31 - 1))(
        collect
    )
    settings(max_examples=60, deadline=None, derandomize=True, database=None)(test)()
    return seen


REGIONS = {
    "ucm": {
        "alpha = 0": lambda a: a == 0,
        "|alpha - 0.5| < 1e-3": lambda a: abs(a - 0.5) < 1e-3,
        "alpha > 0.999": lambda a: a > 0.999,
        "alpha > 0.5": lambda a: a > 0.5,
    },
    "eucm": {
        "alpha = 0": lambda a, b: a == 0,
        "|alpha - 0.5| < 1e-3": lambda a, b: abs(a - 0.5) < 1e-3,
        "alpha > 0.999": lambda a, b: a > 0.999,
        "alpha > 0.5": lambda a, b: a > 0.5,
        "beta < 0.02": lambda a, b: b < 0.02,
        "beta > 9.9": lambda a, b: b > 9.9,
        "beta = 1 (UCM)": lambda a, b: b == 1,
    },
    "ds": {
        "|xi| = 1": lambda xi, a: abs(xi) == 1,
        "|xi| > 0.999": lambda xi, a: abs(xi) > 0.999,
        "xi = 0 (UCM)": lambda xi, a: xi == 0,
        "alpha = 0": lambda xi, a: a == 0,
        "|alpha - 0.5| < 1e-3": lambda xi, a: abs(a - 0.5) < 1e-3,
        "alpha > 0.999": lambda xi, a: a > 0.999,
        "alpha > 0.5": lambda xi, a: a > 0.5,
        "|xi| > 0.999 and alpha > 0.5": lambda xi, a: abs(xi) > 0.999 and a > 0.5,
    },
    "kb4": {
        "all zero (equidistant)": lambda *k: not any(k),
        "k1 at an end": lambda *k: abs(k[0]) == 0.1,
    },
    "radtan": {
        "all zero (pinhole)": lambda *k: not any(k),
        "no tangential terms": lambda *k: k[2] == k[3] == 0,
        "k1 at an end": lambda *k: abs(k[0]) == 0.5,
    },
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--spec", type=Path, default=ROOT / "tests" / "models_spec.py")
    p.add_argument("--tests", type=int, default=8, help="test identities to average over")
    args = p.parse_args(argv)
    module = load_spec(args.spec)
    print(
        f"strategies of {args.spec}: per test of 60 derandomised examples, the mean over "
        f"{args.tests} tests of the draws that land in each region"
    )
    for spec in module.SPECS:
        if spec.name not in REGIONS:
            continue
        counts, distinct = defaultdict(int), 0
        for identity in range(args.tests):
            values = draws(module, spec, identity)
            distinct += len(set(values))
            for value in values:
                for region, inside in REGIONS[spec.name].items():
                    counts[region] += bool(inside(*value))
        regions = ", ".join(
            f"{region}: {counts[region] / args.tests:.1f}" for region in REGIONS[spec.name]
        )
        print(f"  {spec.name:6} {distinct / args.tests:.1f} distinct of 60; {regions}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
