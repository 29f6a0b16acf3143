#!/usr/bin/env python3
"""The way in: set up a development environment for unicam and run the main job or the checks.

    python3 dev.py run     # the main job: self-calibration on the synthetic room (about 10 min)
    python3 dev.py test    # ruff check, ruff format --check, pytest (and its tests marked
                           # isa again under ATEN_CPU_CAPABILITY=avx2 and =default),
                           # mkdocs build --strict
    python3 dev.py demo    # the camera-model table (examples/demo_models.py, about 1 s)
    python3 dev.py mutate  # mutation testing: plant known bugs, see which the tests catch

Standard library only, so it runs on any Python 3.10+ with pip. It creates (or reuses) a
virtual environment in .venv beside this file and installs the project into it with
``pip install -c constraints.txt -e ".[dev]"``. The install is skipped while a stamp in .venv
(a hash of pyproject.toml and constraints.txt) matches and ``import unicam`` works; edit either
file, or delete .venv, to reinstall. Extra arguments after ``test`` go to pytest, after ``run``
to the trainer (``python3 dev.py run --model ucm``), after ``mutate`` to mutation/run.py
(``python3 dev.py mutate --only warp-target-mask-range``).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / "unicam-dev.stamp"
INPUTS = ("pyproject.toml", "constraints.txt")
DEMO = Path("examples") / "demo_models.py"
MUTATE = Path("mutation") / "run.py"
TRAINER = Path("examples") / "selfcalib_euroc.py"
# The main job: the reference trainer on its built-in synthetic sequence, sized for 2 CPU cores.
MAIN_JOB = ["--preset", "cpu", "--model", "ds", "--out", "runs/main"]
ENV = {
    "PYTHONHASHSEED": "0",
    "MPLBACKEND": "Agg",
    "PIP_DISABLE_PIP_VERSION_CHECK": "1",
    # mkdocs-material prints a multi-line end-of-life banner on every build otherwise.
    "NO_MKDOCS_2_WARNING": "1",
}


def say(message: str) -> None:
    print(f"dev.py: {message}", file=sys.stderr, flush=True)


def venv_python() -> Path:
    if os.name == "nt":
        return VENV / "Scripts" / "python.exe"
    return VENV / "bin" / "python"


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env.update(ENV)
    # Leave no trace of an activated environment that is not ours.
    env.pop("PYTHONHOME", None)
    env["VIRTUAL_ENV"] = str(VENV)
    env["PATH"] = str(venv_python().parent) + os.pathsep + env.get("PATH", "")
    return env


# The instruction sets the tests marked `isa` run under again after the main pass, through
# ATEN_CPU_CAPABILITY (which ATen and inductor both honour): what a CI machine with AVX2 only,
# or with no vector unit torch knows, would compute. UNICAM_ISA_PASSES overrides the list
# (comma separated; empty for none).
ISA_PASSES = ("avx2", "default")
# pytest's exit code when every test was deselected (`dev.py test tests/test_io.py`: no isa tests)
NO_TESTS_COLLECTED = 5


def isa_passes() -> list[str]:
    chosen = os.environ.get("UNICAM_ISA_PASSES")
    if chosen is None:
        return list(ISA_PASSES)
    return [name.strip() for name in chosen.split(",") if name.strip()]


def call(command: list[str], quiet: bool = False, env: dict[str, str] | None = None) -> int:
    """Run ``command`` in the repository root; the exit code (output hidden if ``quiet``)."""
    output = subprocess.DEVNULL if quiet else None
    env = {**environment(), **(env or {})}
    try:
        return subprocess.call(command, cwd=ROOT, env=env, stdout=output, stderr=output)
    except OSError as error:
        if quiet:
            return 1
        say(f"cannot run {command[0]}: {error}")
        return 127


def inputs_hash() -> str:
    digest = hashlib.sha256()
    for name in INPUTS:
        path = ROOT / name
        digest.update(name.encode() + b"\0")
        digest.update(path.read_bytes() if path.exists() else b"<missing>")
        digest.update(b"\0")
    return digest.hexdigest()


def venv_works() -> bool:
    python = venv_python()
    return python.exists() and call([str(python), "-c", "import sys"], quiet=True) == 0


def unicam_importable() -> bool:
    """``import unicam`` works in the venv and finds this checkout (not a stale copy)."""
    check = (
        "import pathlib, sys, unicam; "
        "sys.exit(pathlib.Path(unicam.__file__).resolve().parent.parent "
        f"!= pathlib.Path({str(ROOT)!r}))"
    )
    # -I: isolated, so the checkout's own unicam/ in the working directory does not count.
    return call([str(venv_python()), "-I", "-c", check], quiet=True) == 0


def create_venv() -> None:
    if VENV.exists():
        say(f"recreating {VENV.name} (its python does not run)")
    else:
        say(f"creating {VENV.name} with {sys.executable} (Python {sys.version.split()[0]})")
    base = [sys.executable, "-m", "venv", "--clear"]
    if subprocess.call([*base, str(VENV)], cwd=ROOT) == 0 and venv_works():
        return
    # Some distributions ship Python without ensurepip (Debian's python3-venv): make the venv
    # without pip and let the system pip install pip into it.
    say("python -m venv failed; retrying without ensurepip, bootstrapping pip with the system pip")
    if subprocess.call([*base, "--without-pip", str(VENV)], cwd=ROOT) != 0 or not venv_works():
        sys.exit(f"dev.py: could not create {VENV}; install your Python's venv module")
    pip = [sys.executable, "-m", "pip", "--python", str(venv_python()), "install", "pip"]
    if subprocess.call(pip, cwd=ROOT) != 0:
        sys.exit(f"dev.py: could not install pip into {VENV}; install your Python's venv module")


def ensure_env() -> Path:
    """Create or reuse .venv with the project installed; return the venv's python."""
    if sys.version_info < (3, 10):  # noqa: UP036 -- this script may be run by any python3
        sys.exit(f"dev.py: unicam needs Python 3.10+, this is {sys.version.split()[0]}")
    if not venv_works():
        create_venv()
    python = venv_python()
    wanted = inputs_hash()
    current = STAMP.read_text().strip() if STAMP.exists() else None
    if current == wanted and unicam_importable():
        return python
    if current is None:
        reason = "new environment"
    elif current != wanted:
        reason = "pyproject.toml or constraints.txt changed"
    else:
        reason = "import unicam failed, or found another checkout"
    say(f"installing unicam[dev] into {VENV.name} ({reason}); the first time takes a few minutes")
    STAMP.unlink(missing_ok=True)
    pip = [str(python), "-m", "pip", "install"]
    # Editable installs from pyproject.toml alone need pip >= 21.3 (PEP 660).
    code = call([*pip, "--quiet", "pip>=21.3"])
    if code == 0:
        code = call([*pip, "--quiet", "-c", "constraints.txt", "-e", ".[dev]"])
    if code != 0:
        sys.exit(code)
    if not unicam_importable():
        say("installed, but `import unicam` still fails in .venv")
        sys.exit(1)
    STAMP.write_text(wanted + "\n")
    say("environment ready")
    return python


def run(python: Path, args: list[str]) -> int:
    command = [TRAINER.as_posix(), *MAIN_JOB, *args]
    say(f"running {' '.join(command)}")
    return call([str(python), *command])


def demo(python: Path) -> int:
    say(f"running {DEMO.as_posix()}")
    return call([str(python), str(DEMO)])


def mutate(python: Path, args: list[str]) -> int:
    say(f"running {' '.join([MUTATE.as_posix(), *args])}")
    return call([str(python), MUTATE.as_posix(), *args])


def test(python: Path, pytest_args: list[str]) -> int:
    with tempfile.TemporaryDirectory(prefix="unicam-site-") as site:
        steps = [
            ("ruff check .", ["-m", "ruff", "check", "."], {}),
            ("ruff format --check .", ["-m", "ruff", "format", "--check", "."], {}),
            (" ".join(["pytest", *pytest_args]), ["-m", "pytest", *pytest_args], {}),
        ]
        # Compiled code and the eager fast paths round differently on each instruction set:
        # their tests run again as a machine with fewer vector instructions would run them.
        for isa in isa_passes():
            args = ["-m", "isa", *pytest_args]
            title = f"ATEN_CPU_CAPABILITY={isa} pytest {' '.join(args)}"
            steps.append((title, ["-m", "pytest", *args], {"ATEN_CPU_CAPABILITY": isa}))
        steps.append(
            (
                "mkdocs build --strict",
                ["-m", "mkdocs", "build", "--strict", "--site-dir", site],
                {},
            )
        )
        for title, command, env in steps:
            say(f"==> {title}")
            code = call([str(python), *command], env=env)
            if code == NO_TESTS_COLLECTED and "ATEN_CPU_CAPABILITY" in env:
                say("no test marked isa among the ones chosen")
                continue
            if code != 0:
                say(f"FAILED: {title} (exit code {code})")
                return code
    say("all checks passed")
    return 0


def parser() -> argparse.ArgumentParser:
    main = argparse.ArgumentParser(
        prog="dev.py",
        description="Set up .venv (pip install -c constraints.txt -e '.[dev]', skipped when "
        "nothing changed) and run one of the commands below.",
    )
    commands = main.add_subparsers(dest="command", metavar="COMMAND", required=True)
    commands.add_parser(
        "run",
        help="the main job: learn a DS camera's intrinsics from the synthetic room's video "
        "(examples/selfcalib_euroc.py --preset cpu, about 10 minutes on 2 cores); extra "
        "arguments go to the trainer",
        description="Run examples/selfcalib_euroc.py " + " ".join(MAIN_JOB) + " [ARGS...] "
        "with the venv's python: it prints the learned and the true intrinsics and the mapping "
        "error, and writes runs/main/.",
        usage="dev.py run [TRAINER_ARGS...]",
    )
    commands.add_parser(
        "demo",
        help="the camera-model table (examples/demo_models.py)",
        description="Run examples/demo_models.py with the venv's python.",
    )
    commands.add_parser(
        "mutate",
        help="mutation testing: plant each bug of mutation/catalogue.py in a temporary copy of "
        "the repository, run the tests of the mutated module, report caught / survived / stale "
        "(an hour or more on 2 cores; --only ID, --module FILE or --sample N for less); extra arguments "
        "go to mutation/run.py (see dev.py mutate --help)",
        description="Run mutation/run.py with the venv's python: for each mutation of "
        "mutation/catalogue.py (a file, an exact snippet, its replacement, the bug it stands "
        "for), write it into a temporary copy of the repository (never the working tree), run "
        "the tests mapped to that module with a timeout, and report it as caught (naming the "
        "test), survived, equivalent (declared, with the reason) or stale (its snippet is no "
        "longer in the file), with totals, as a table and as JSON (runs/mutation/report.json). "
        "Exits 1 if any mutation survived or is stale.",
        usage="dev.py mutate [--only ID ...] [--module FILE ...] [--sample N] [--jobs N] "
        "[--timeout S] [--list] [--json PATH]",
        add_help=False,
    )
    commands.add_parser(
        "test",
        help="the test suite, lint and the docs build; extra arguments go to pytest",
        description="Run, stopping at the first failure: ruff check ., ruff format --check ., "
        "python -m pytest [PYTEST_ARGS...], the tests among them marked isa again with "
        "ATEN_CPU_CAPABILITY=avx2 and =default (UNICAM_ISA_PASSES=avx2,default: the list; "
        "empty: none), mkdocs build --strict (into a temporary folder).",
        usage="dev.py test [PYTEST_ARGS...]",
    )
    return main


def main(argv: list[str]) -> int:
    # Everything after `test` belongs to pytest, after `run` to the trainer, after `mutate` to
    # mutation/run.py (argparse would try to read `-k expr` itself); only `-h` / `--help` stay
    # with argparse, except for `mutate`, whose own --help lists its options.
    if argv[:1] == ["mutate"]:
        return mutate(ensure_env(), argv[2:] if argv[1:2] == ["--"] else argv[1:])
    if argv[:1] in (["test"], ["run"]) and argv[1:] not in (["-h"], ["--help"]):
        rest = argv[2:] if argv[1:2] == ["--"] else argv[1:]
        return (test if argv[0] == "test" else run)(ensure_env(), rest)
    args = parser().parse_args(argv)
    if args.command == "demo":
        return demo(ensure_env())
    return test(ensure_env(), [])


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except KeyboardInterrupt:
        sys.exit(130)
