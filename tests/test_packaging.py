"""The wheel is complete: built from this tree, installed into a clean venv and run there.

The slow test builds the wheel (``uv build --wheel``, or ``python -m build --wheel`` where
uv is not installed), installs it into a new venv without system site-packages (its
dependencies from the registry, constrained by ``requirements/runtime.txt``), and runs
``safetouch demo`` and ``safetouch run fig7`` from a folder outside the source tree (both
in one process, through the installed ``safetouch`` console-script entry point) — so the
robot, controller and scenario files must come from the wheel's package data. Compiling
every numba kernel afresh in the new venv costs about two minutes of CPU: the compile the
test session's warm-up has just done for the checkout. So, once the warm-up is done, the
test copies the checkout's kernel cache
(``__pycache__/*_kernels.*.nbi|nbc``, or their folder under ``NUMBA_CACHE_DIR`` when the
session sets it) beside each installed kernel module whose source is
byte-identical (numba keys its cache by the source file's hash and the function's
bytecode, so an entry for other code is never used). ``SAFETOUCH_PACKAGING_COMPILE=1``
skips the copy, to time what a user's first run costs. ``SAFETOUCH_SKIP_PACKAGING=1``
skips the test locally (CI runs it as part of ``make test``). Downloaded wheels are kept
in ``~/.cache/safetouch-wheelhouse`` (or ``SAFETOUCH_WHEELHOUSE``); a run installs from
there without asking the registry, and downloads only when a wheel is missing.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RUNTIME_LOCK = ROOT / "requirements" / "runtime.txt"
DEV_LOCK = ROOT / "requirements" / "dev.txt"
SKIP_ENV = "SAFETOUCH_SKIP_PACKAGING"


def _pins(path: Path) -> dict[str, str]:
    """``{normalised name: version}`` of a pip lock file (following ``-r`` includes)."""
    out: dict[str, str] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("-r "):
            out.update(_pins(path.parent / line[3:].strip()))
        elif "==" in line:
            name, version = line.split("==", 1)
            out[re.sub(r"[-_.]+", "-", name).lower()] = version.strip()
    return out


def _pyproject_pins(reqs: list[str]) -> dict[str, str]:
    out = {}
    for req in reqs:
        name, sep, version = req.partition("==")
        assert sep, f"pyproject.toml: {req!r} is not an exact pin"
        out[re.sub(r"[-_.]+", "-", name).lower()] = version
    return out


def test_pyproject_pins_agree_with_the_locks() -> None:
    """The locks are the truth; pyproject.toml's exact pins must not drift from them."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    runtime, dev = _pins(RUNTIME_LOCK), _pins(DEV_LOCK)
    for name, version in _pyproject_pins(project["dependencies"]).items():
        assert runtime.get(name) == version, f"dependency {name}=={version} vs runtime lock"
    for name, version in _pyproject_pins(project["optional-dependencies"]["dev"]).items():
        assert dev.get(name) == version, f"dev extra {name}=={version} vs dev lock"
    assert set(runtime.items()) <= set(dev.items()), "dev.txt must include runtime.txt"


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> str:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _uv() -> str | None:
    """The uv executable (``uv`` of the dev lock, or ``SAFETOUCH_UV``), or None."""
    path = os.environ.get("SAFETOUCH_UV")
    if path:
        return path
    try:
        import uv  # type: ignore[import-not-found,unused-ignore]

        return str(uv.find_uv_bin())
    except (ImportError, FileNotFoundError):
        return None


def _cache_folder(source: Path) -> Path:
    """Where numba keeps the cache of the kernel module ``source`` in this process: its
    ``__pycache__``, or under ``NUMBA_CACHE_DIR`` when that is set (numba's own
    ``UserProvidedCacheLocator`` names the folder)."""
    folder = os.environ.get("NUMBA_CACHE_DIR")
    if not folder:
        return source.parent / "__pycache__"
    from numba.core.caching import UserProvidedCacheLocator

    return Path(folder) / UserProvidedCacheLocator.get_suitable_cache_subpath(str(source))


def _seed_kernel_cache(installed: Path) -> int:
    """Copy the checkout's numba cache files of every kernel module whose installed source
    (under the package folder ``installed``) is byte-identical to the checkout's; the
    number of files copied."""
    copied = 0
    package = ROOT / "src" / "safetouch"
    for source in package.rglob("*_kernels.py"):
        target = installed / source.relative_to(package)
        if not target.is_file() or target.read_bytes() != source.read_bytes():
            continue
        cache = _cache_folder(source)
        for entry in [*cache.glob(f"{source.stem}.*.nbi"), *cache.glob(f"{source.stem}.*.nbc")]:
            (target.parent / "__pycache__").mkdir(exist_ok=True)
            shutil.copy2(entry, target.parent / "__pycache__" / entry.name)
            copied += 1
    return copied


_DEMO_THEN_FIG7 = """
import sys
from importlib.metadata import entry_points

import safetouch

print("safetouch at", safetouch.__file__, flush=True)
(command,) = entry_points(group="console_scripts", name="safetouch")
main = command.load()
assert main(["demo", "--out", "out"]) == 0, "safetouch demo failed"
assert main(["run", "fig7", "--out", "out"]) == 0, "safetouch run fig7 failed"
"""
"""``safetouch demo`` then ``safetouch run fig7``, as the installed command runs them."""


@pytest.mark.packaging
@pytest.mark.skipif(bool(os.environ.get(SKIP_ENV)), reason=f"{SKIP_ENV} is set")
def test_wheel_installs_into_a_clean_venv_and_runs(
    tmp_path: Path, warm_up_waiter: Callable[[], None]
) -> None:
    try:
        import build  # noqa: F401  (the wheel builder of the dev extra)
    except ImportError:
        if os.environ.get("CI"):
            raise
        pytest.skip("`build` is not installed (pip install -r requirements/dev.txt)")
    # A clean environment: nothing of this checkout or its venv leaks into the children.
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONPATH", "VIRTUAL_ENV", "NUMBA_CACHE_DIR")
    }
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")
    dist = tmp_path / "dist"
    uv = _uv()
    # The same isolated PEP 517 build either way; uv's keeps the build backend in its
    # cache (2.5 s of CPU against 6 s for `build`, which pip-installs it every time).
    builder = (
        [uv, "build", "--wheel", "--out-dir"]
        if uv
        else [sys.executable, "-m", "build", "--wheel", "--outdir"]
    )
    _run(
        [*builder, str(dist), str(ROOT)],
        tmp_path,
        {**env, "PYTHONPATH": os.environ.get("PYTHONPATH", "")},
        600,
    )
    (wheel,) = dist.glob("safetouch-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for data in (
        "robots/cora.toml",
        "robots/iiwa14.toml",
        "control/default.toml",
        "sim/scenarios/fig7.toml",
        "py.typed",
    ):
        assert f"safetouch/{data}" in names, f"the wheel lacks safetouch/{data}"

    # A clean venv (no pip of its own, no system site-packages); this interpreter's pip
    # installs into it (`--python`). Runtime wheels come from the registry, constrained by
    # the lock, through a download cache kept between runs (SAFETOUCH_WHEELHOUSE).
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path, env, 120)
    py, cli = venv / "bin" / "python", venv / "bin" / "safetouch"
    pip = [sys.executable, "-m", "pip", "--python", str(py), "--quiet"]
    wheelhouse = Path(
        os.environ.get("SAFETOUCH_WHEELHOUSE", Path.home() / ".cache" / "safetouch-wheelhouse")
    )
    # uv (the dev lock's) installs the same wheels in under a second once its cache
    # (~/.cache/uv) holds them, pip in ~40 s of CPU; pip where uv is not installed.
    # (neither compiles the installed modules to bytecode)
    installer = (
        [uv, "pip", "install", "--python", str(py)] if uv else [*pip, "install", "--no-compile"]
    )
    install = [
        *installer,
        "--quiet",
        "--no-index",
        "--find-links",
        str(wheelhouse),
        "-c",
        str(RUNTIME_LOCK),
        str(wheel),
    ]
    # From the wheelhouse alone first: a `pip download` resolves the whole lock against
    # the registry again (~28 s of CPU) even when every wheel is there. Only when a
    # wheel is missing (a first run, a changed lock) does it fetch them.
    offline = subprocess.run(install, cwd=tmp_path, env=env, capture_output=True, timeout=900)
    if offline.returncode != 0:
        _run([*pip, "download", "-d", str(wheelhouse), "-r", str(RUNTIME_LOCK)], tmp_path, env, 900)
        _run(install, tmp_path, env, 900)
    work = tmp_path / "elsewhere"  # outside the source tree
    work.mkdir()
    (installed,) = venv.glob("lib/python*/site-packages/safetouch")
    if not os.environ.get("SAFETOUCH_PACKAGING_COMPILE"):
        warm_up_waiter()  # the checkout's kernels are compiled and cached by now
        _seed_kernel_cache(installed)
    assert cli.is_file(), "the wheel installs no `safetouch` command"
    usage = _run([str(cli), "--help"], work, env, 300)  # the command itself starts
    assert "demo" in usage and "run" in usage, usage
    # `safetouch demo` and `safetouch run fig7` in ONE process, through the installed
    # `safetouch` console-script entry point (the function the command runs): a second
    # process would import (and, with PYTHONDONTWRITEBYTECODE, compile) numpy,
    # matplotlib, MuJoCo... and load the kernels again, ~8 s of CPU.
    out = _run([str(py), "-c", _DEMO_THEN_FIG7], work, env, 900)
    where = out.split("safetouch at ", 1)[1].splitlines()[0]
    assert Path(where).is_relative_to(installed), f"safetouch imported from {where}"
    for name in ("cora.urdf", "cora.xml", "cora.png"):
        assert (work / "out" / name).stat().st_size > 0, f"demo wrote no {name}"
    folder = work / "out" / "fig7"
    for name in (
        "metrics.json",
        "recording.npz",
        "meta.json",
        "hand_path.png",
        "skin_force.png",
        "summary.png",
        "storyboard.png",
        "animation.gif",
    ):
        assert (folder / name).stat().st_size > 0, f"run fig7 wrote no {name}"
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["checks"] and all(metrics["checks"].values()), metrics["checks"]
