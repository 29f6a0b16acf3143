#!/usr/bin/env python3
"""Mutation testing for unicam: plant one bug at a time and see whether the tests notice.

Every mutation is declared in ``mutation/catalogue.py``: a file, the exact original snippet, its
replacement and the bug it stands for. This script copies the repository (the files git tracks
or would track) into a temporary folder, never touching the working tree; then, for each
mutation, it writes the mutated file into the copy, runs only the tests relevant to that module
(``TESTS`` in the catalogue, in order, stopping at the first failure, under a timeout) and puts
the original back. A mutation is

- ``caught``: a test failed (the first one is named), or the tests ran past the timeout;
- ``survived``: every test passed with the bug in place, so the suite cannot tell;
- ``stale``: its snippet is no longer in the file (or not once), so the catalogue needs updating;
  a stale mutation is reported, never silently skipped.

Before the mutations, every test path they use runs once on the unmutated copy (the baseline):
a test that fails there would make every mutation look caught, so the run stops.

    python3 dev.py mutate                     # the whole catalogue (an hour or more on 2 cores)
    python3 dev.py mutate --only warp-target-mask fit-report-max
    python3 dev.py mutate --module unicam/convert.py --jobs 2
    python3 dev.py mutate --sample 6 --seed 1 # a random sample, as a quick check
    python3 dev.py mutate --list              # the catalogue, nothing run

Prints a table and the totals, writes them as JSON (``--json``, default
runs/mutation/report.json) and exits 1 when a mutation survived or is stale.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from catalogue import MUTATIONS, TESTS, Mutation  # noqa: E402

DEFAULT_TIMEOUT = 600.0
PYTEST = ["-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--no-header", "-rfE"]


@dataclass
class Result:
    id: str
    file: str
    description: str
    status: str  # caught | survived | equivalent | stale | timeout | error
    caught_by: str = ""
    seconds: float = 0.0
    tests: list[str] = field(default_factory=list)
    detail: str = ""


#: Test paths of the catalogue that this checkout lacks, left out (--allow-missing-tests).
SKIP_PATHS: set[str] = set()


def tests_for(mutation: Mutation) -> list[str]:
    if mutation.tests:
        tests = list(mutation.tests)
    else:
        try:
            tests = list(TESTS[mutation.file])
        except KeyError:
            raise SystemExit(
                f"mutation {mutation.id}: no TESTS entry for {mutation.file}"
            ) from None
    return [t for t in tests if t.split("::")[0] not in SKIP_PATHS]


def missing_test_paths(root: Path) -> list[str]:
    named = {
        t.split("::")[0] for m in MUTATIONS for t in (*m.first, *(m.tests or TESTS.get(m.file, ())))
    }
    return sorted(path for path in named if not (root / path).exists())


def occurrences(mutation: Mutation, root: Path) -> int:
    path = root / mutation.file
    if not path.is_file():
        return 0
    return path.read_text().count(mutation.original)


def copy_repository(destination: Path) -> None:
    """The files git tracks or would track (untracked ones that are not ignored), copied."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout.split(b"\0")
    for name in filter(None, listed):
        source = ROOT / os.fsdecode(name)
        if not source.exists():  # deleted in the working tree, not yet in the index
            continue
        target = destination / os.fsdecode(name)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(source, target)  # follows symlinks: the copy holds the data itself


def environment(copy: Path) -> dict[str, str]:
    env = dict(os.environ)
    # The copy's unicam before the editable install's (which points at the working tree), and no
    # bytecode: a mutation and its undo can fall in the same second with the same file size,
    # and a cached .pyc would then hide one of them.
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(copy), env.get("PYTHONPATH")]))
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env["PYTHONHASHSEED"] = "0"
    env.setdefault("MPLBACKEND", "Agg")
    env.pop("UNICAM_HYPOTHESIS", None)  # the suite's own bounded examples
    return env


def check_copy_is_imported(copy: Path) -> None:
    code = "import unicam, pathlib; print(pathlib.Path(unicam.__file__).resolve())"
    found = subprocess.run(
        [sys.executable, "-c", code],
        cwd=copy,
        env=environment(copy),
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    if not Path(found).is_relative_to(copy.resolve()):
        raise SystemExit(f"mutate: the tests would import {found}, not the copy in {copy}")


_SUMMARY = re.compile(r"^(FAILED|ERROR) (\S+)")


def run_tests(copy: Path, tests: list[str], timeout: float) -> tuple[str, str, float, str]:
    """(status, the first failing test, seconds, the output's tail) of one pytest run."""
    start = time.perf_counter()
    try:
        done = subprocess.run(
            [sys.executable, *PYTEST, *tests],
            cwd=copy,
            env=environment(copy),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return "timeout", f"(ran past {timeout:g} s)", time.perf_counter() - start, ""
    seconds = time.perf_counter() - start
    output = done.stdout + done.stderr
    tail = "\n".join(output.splitlines()[-15:])
    if done.returncode == 0:
        return "passed", "", seconds, tail
    if done.returncode in (4, 5):  # a usage error (a test id that is not there) or no test
        return "error", f"(pytest exit {done.returncode}: usage error or no test)", seconds, tail
    for line in output.splitlines():
        match = _SUMMARY.match(line)
        if match:
            return "failed", match[2], seconds, tail
    return "failed", f"(pytest exit {done.returncode})", seconds, tail


def mutate_and_test(mutation: Mutation, copy: Path, timeout: float) -> Result:
    tests = tests_for(mutation)
    result = Result(mutation.id, mutation.file, mutation.description, "stale", tests=tests)
    path = copy / mutation.file
    original = path.read_text()
    count = original.count(mutation.original)
    if count != 1:
        result.detail = (
            "snippet not found" if count == 0 else f"snippet found {count} times (must be once)"
        )
        return result
    path.write_text(original.replace(mutation.original, mutation.replacement))
    try:
        status, first, seconds, tail = "passed", "", 0.0, ""
        if mutation.first:  # where it should show: a small run, the whole set only if it passes
            status, first, seconds, tail = run_tests(copy, list(mutation.first), timeout)
        if status == "passed":
            status, first, more, tail = run_tests(copy, tests, timeout)
            seconds += more
    finally:
        path.write_text(original)
    result.seconds = round(seconds, 1)
    result.caught_by = first
    result.status = {"passed": "survived", "failed": "caught"}.get(status, status)
    if result.status == "survived" and mutation.equivalent:
        result.status = "equivalent"
        result.detail = mutation.equivalent
    elif result.status == "caught" and mutation.equivalent:
        result.detail = "declared equivalent, but a test tells it apart: drop the declaration"
    elif result.status != "caught":
        result.detail = tail
    return result


def baseline(copy: Path, tests: list[str], timeout: float) -> None:
    """Every test path the chosen mutations use, once, on the unmutated copy."""
    print(f"baseline: {len(tests)} test paths on the unmutated copy", flush=True)
    status, first, seconds, tail = run_tests(copy, tests, timeout)
    print(f"  {status} in {seconds:.0f} s", flush=True)
    if status != "passed":
        raise SystemExit(f"mutate: the unmutated tests fail ({first}); fix them first:\n{tail}")


def table(results: list[Result]) -> str:
    rows = [("id", "file", "status", "caught by", "s")]
    for r in results:
        by = r.caught_by if r.status in ("caught", "timeout") else r.detail.splitlines()[0:1]
        by = by if isinstance(by, str) else (by[0] if by else "")
        rows.append((r.id, r.file, r.status, by, f"{r.seconds:.0f}"))
    widths = [min(max(len(row[i]) for row in rows), 70) for i in range(5)]
    lines = []
    for index, row in enumerate(rows):
        cells = [cell[: widths[i]].ljust(widths[i]) for i, cell in enumerate(row)]
        lines.append("  ".join(cells).rstrip())
        if index == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def totals(results: list[Result]) -> dict[str, int | float]:
    statuses = ("caught", "timeout", "survived", "equivalent", "stale", "error")
    counts: dict[str, int | float] = {status: 0 for status in statuses}
    for r in results:
        counts[r.status] += 1
    counts["tried"] = sum(counts[s] for s in ("caught", "timeout", "survived", "equivalent"))
    # The score leaves out the mutations shown equivalent: no test can tell them apart.
    scored = counts["caught"] + counts["timeout"] + counts["survived"]
    killed = counts["caught"] + counts["timeout"]
    counts["score_percent"] = round(100 * killed / scored, 1) if scored else 0.0
    return counts


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dev.py mutate",
        description="Plant the single-point mutations of mutation/catalogue.py one at a time in "
        "a temporary copy of the repository, run the tests relevant to each mutated module and "
        "report each mutation as caught (with the test that caught it), survived or stale.",
    )
    p.add_argument("--only", nargs="+", metavar="ID", help="run only these mutations")
    p.add_argument("--module", nargs="+", metavar="FILE", help="run only mutations of these files")
    p.add_argument("--sample", type=int, metavar="N", help="run N mutations drawn at random")
    p.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    p.add_argument(
        "--timeout",
        type=float,
        default=DEFAULT_TIMEOUT,
        metavar="S",
        help=f"seconds one mutation's tests may take; past it the mutation counts as caught "
        f"(default {DEFAULT_TIMEOUT:g})",
    )
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="mutations run in parallel")
    p.add_argument("--no-baseline", action="store_true", help="skip the unmutated test run")
    p.add_argument(
        "--allow-missing-tests",
        action="store_true",
        help="leave out test files the catalogue names but this checkout lacks (to run the "
        "catalogue against an older suite) instead of stopping",
    )
    p.add_argument(
        "--json",
        default=str(ROOT / "runs" / "mutation" / "report.json"),
        metavar="PATH",
        help="where to write the report (default runs/mutation/report.json)",
    )
    p.add_argument("--list", action="store_true", help="list the catalogue and exit")
    return p


def select(args: argparse.Namespace) -> list[Mutation]:
    chosen = list(MUTATIONS)
    ids = [m.id for m in MUTATIONS]
    if len(set(ids)) != len(ids):
        raise SystemExit("mutate: catalogue ids must be unique")
    if args.only:
        unknown = sorted(set(args.only) - set(ids))
        if unknown:
            raise SystemExit(f"mutate: unknown mutation ids {unknown}")
        chosen = [m for m in chosen if m.id in args.only]
    if args.module:
        chosen = [m for m in chosen if m.file in args.module]
    if args.sample is not None:
        chosen = random.Random(args.seed).sample(chosen, min(args.sample, len(chosen)))
    return chosen


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    chosen = select(args)
    if args.list:
        for m in chosen:
            count = occurrences(m, ROOT)
            mark = "" if count == 1 else f"  [stale: snippet found {count} times]"
            print(f"{m.id:34} {m.file:32} {m.description}{mark}")
        print(f"{len(chosen)} mutations in {len({m.file for m in chosen})} files")
        return 0
    if not chosen:
        raise SystemExit("mutate: no mutation selected")
    missing = missing_test_paths(ROOT)
    if missing and not args.allow_missing_tests:
        raise SystemExit(f"mutate: the catalogue names test paths that do not exist: {missing}")
    SKIP_PATHS.update(missing)
    if missing:
        print(f"leaving out missing test paths: {', '.join(missing)}")
    if any(not tests_for(m) for m in chosen):
        raise SystemExit("mutate: a mutation has no test left to run")
    jobs = max(1, args.jobs)
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="unicam-mutate-") as scratch:
        copies = []
        for index in range(min(jobs, len(chosen))):
            copy = Path(scratch) / f"copy{index}"
            copy_repository(copy)
            copies.append(copy)
        check_copy_is_imported(copies[0])
        stale = [m for m in chosen if occurrences(m, copies[0]) != 1]
        live = [m for m in chosen if m not in stale]
        if live and not args.no_baseline:
            union = list(dict.fromkeys(t for m in live for t in (*m.first, *tests_for(m))))
            baseline(copies[0], union, max(args.timeout, 3600.0))
        results: dict[str, Result] = {}
        for m in stale:
            results[m.id] = mutate_and_test(m, copies[0], args.timeout)
        free = list(copies)
        with concurrent.futures.ThreadPoolExecutor(len(copies)) as pool:
            pending = {}
            # the trainer's tests take minutes: start those first so the run ends sooner
            queue = sorted(live, key=lambda m: "trainer" not in " ".join((*m.first, *tests_for(m))))
            while queue or pending:
                while queue and free:
                    m = queue.pop(0)
                    copy = free.pop()
                    pending[pool.submit(mutate_and_test, m, copy, args.timeout)] = (m, copy)
                done, _ = concurrent.futures.wait(
                    pending, return_when=concurrent.futures.FIRST_COMPLETED
                )
                for future in done:
                    m, copy = pending.pop(future)
                    free.append(copy)
                    r = future.result()
                    results[m.id] = r
                    where = r.caught_by if r.status in ("caught", "timeout") else ""
                    print(f"{r.status:8} {r.seconds:6.1f} s  {m.id}  {where}", flush=True)
    ordered = [results[m.id] for m in chosen]
    summary = totals(ordered)
    print()
    print(table(ordered))
    print()
    print(
        f"tried {summary['tried']}: caught {summary['caught']}, timeout {summary['timeout']}, "
        f"survived {summary['survived']}, equivalent {summary['equivalent']}; "
        f"stale {summary['stale']}, error {summary['error']}; "
        f"score {summary['score_percent']} % ({time.perf_counter() - started:.0f} s)"
    )
    for r in ordered:
        if r.status in ("survived", "equivalent", "stale", "error"):
            print(f"\n{r.status}: {r.id} ({r.file}): {r.description}\n{r.detail}")
    report = Path(args.json)
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(
        json.dumps({"totals": summary, "mutations": [asdict(r) for r in ordered]}, indent=2) + "\n"
    )
    print(f"\nwrote {report}")
    return 0 if summary["survived"] == summary["stale"] == summary["error"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
