"""The package works outside the checkout: build the wheel, install it into a fresh venv,
and run the README's plan example, `evaluate --quick` and `figures` from a folder that is
not the checkout. evaluate's tables must be the checkout's, byte for byte.

The fresh venv has no pip of its own (the test's pip installs into it) and takes its
dependencies from the test's own environment: a path line in a .pth file (that
environment's own .pth files, the checkout's editable install among them, are not
processed). The wheel is built without an isolated build env and installed without its
dependencies: those two steps took 35-70 s of the suite, and `make install` on a clean
clone already installs the dependencies from pyproject.toml. What the wheel asks for is
checked instead: its Requires-Dist must be pyproject.toml's dependencies."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ("pyproject.toml", "README.md", "protean_mav", "sitl", "missions")

# one worker builds the venv for every test here (xdist --dist loadgroup, see Makefile)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("wheel")]


def _run(args, cwd, timeout=600, env=None) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)
    assert proc.returncode == 0, f"{' '.join(map(str, args))} failed:\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv bin folder, a scratch folder outside the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy: building in the worktree would leave build/ and egg-info
    src.mkdir()
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for name in SOURCE:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, symlinks=True, ignore=skip)
        else:
            shutil.copy2(p, src / name)
    dist = tmp / "dist"
    # the build backend pyproject.toml names is in the test extra: no isolated build env
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          "--disable-pip-version-check", "-w", dist, src], tmp)
    wheel = next(dist.glob("protean_mav-*.whl"))
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", venv], tmp)  # this pip installs
    bin_ = venv / "bin"
    fresh_site = Path(_run([bin_ / "python", "-c", "import sysconfig; "
                            "print(sysconfig.get_paths()['purelib'])"], tmp).stdout.strip())
    (fresh_site / "_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run([sys.executable, "-m", "pip", "--python", bin_ / "python", "install", "-q",
          "--disable-pip-version-check", "--no-compile", "--no-deps", wheel], tmp)
    work = tmp / "user"
    work.mkdir()
    return bin_, work, wheel


def _env(bin_: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.update(MPLBACKEND="Agg", PATH=f"{bin_}{os.pathsep}{env.get('PATH', '')}")
    return env


def test_the_wheel_carries_the_bundled_missions(installed):
    bin_, work, _wheel = installed
    out = _run([bin_ / "python", "-c", "import protean_mav, protean_mav.mission.bundled as b; "
                "print(protean_mav.__file__); print(','.join(b.names()))"], work,
               env=_env(bin_)).stdout.splitlines()
    assert "site-packages" in out[0] and not out[0].startswith(str(ROOT))
    assert out[1].split(",") == sorted(p.stem for p in (ROOT / "missions").glob("*.geojson"))


def test_readme_plan_example_runs_outside_the_checkout(installed):
    bin_, work, _wheel = installed
    p = _run([bin_ / "protean-mav", "plan", "missions/case1_octagon.geojson", "-o", "out/case1",
              "--json"], work, env=_env(bin_))
    info = json.loads(p.stdout)
    assert info["alpha_m"] == 1.7 and (work / "out" / "case1" / "mission.plan").is_file()


def test_evaluate_quick_from_the_wheel_writes_the_checkouts_tables(installed, quick_evaluation):
    bin_, work, _wheel = installed
    _run([bin_ / "protean-mav", "evaluate", "--quick", "-q", "-o", "res"], work, env=_env(bin_))
    got = (work / "res" / "results.md").read_text(encoding="utf-8")
    checkout = quick_evaluation[0] / "results.md"  # the checkout's own run of the command
    assert got == checkout.read_text(encoding="utf-8")


def test_figures_from_the_wheel(installed):
    bin_, work, _wheel = installed
    _run([bin_ / "protean-mav", "figures", "-q", "-o", "figs", "--only", "fig7,fig8"], work,
         env=_env(bin_))
    assert sorted(p.name for p in (work / "figs").iterdir()) == ["fig7.png", "fig8.png"]


def test_the_sitl_installs_inside_our_namespace(installed):
    """PyPI has a package named `sitl`: ours is protean_mav.sitl, and nothing named sitl
    lands at the top of site-packages. protean-sitl and `python -m protean_mav.sitl` run."""
    bin_, work, _wheel = installed
    out = _run([bin_ / "python", "-c", "import sysconfig, protean_mav.sitl as s; "
                "print(sysconfig.get_paths()['purelib']); print(s.__file__)"], work,
               env=_env(bin_)).stdout.splitlines()
    site = Path(out[0])
    assert Path(out[1]) == site / "protean_mav" / "sitl" / "__init__.py"
    assert not (site / "sitl").exists() and not (site / "sitl.py").exists()
    tops = {p.name for p in site.iterdir()}
    assert "protean_mav" in tops and not any(n.split("-")[0] == "sitl" for n in tops)
    record = next(site.glob("protean_mav-*.dist-info")) / "RECORD"
    files = [line.split(",")[0] for line in record.read_text().splitlines()]
    assert "protean_mav/sitl/vehicle.py" in files
    assert not [f for f in files if f.startswith("sitl/")]
    for cmd in ([bin_ / "protean-sitl", "--help"],
                [bin_ / "python", "-m", "protean_mav.sitl", "--help"]):
        assert "Usage: protean-sitl" in _run(cmd, work, env=_env(bin_)).stdout


def test_the_wheel_asks_for_pyprojects_dependencies(installed):
    _bin, _work, wheel = installed
    with zipfile.ZipFile(wheel) as z:
        meta = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        lines = z.read(meta).decode("utf-8").splitlines()
    required = sorted(str(Requirement(ln.split(":", 1)[1])) for ln in lines
                      if ln.startswith("Requires-Dist:") and "extra ==" not in ln)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert required == sorted(str(Requirement(r)) for r in project["dependencies"])
    assert required  # a wheel that asks for nothing would pass the comparison with an empty list
