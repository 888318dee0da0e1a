"""The built wheel works outside the checkout: it compiles the FMUs into the package, carries the
scenarios, systems and shipped policies, installs under the one import name `seaair`, and runs from a
folder that knows nothing of the repository.

Slow (the wheel's CMake build and a fresh venv, about a minute): `pytest -m 'not slow'` skips it."""
from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from conftest import ROOT

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                            "-w", str(dist), str(ROOT)], capture_output=True, text=True, cwd=tmp, timeout=600)
    assert build.returncode == 0, build.stdout + build.stderr
    (wheel,) = dist.glob("seaair-*.whl")
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # The dependencies (torch, fmpy, ...) come from this test's environment, appended after the fresh venv's
    # own site-packages: a path line in a .pth file adds that folder without running its .pth files, so the
    # checkout's editable install is not seen and `import seaair` can only find the wheel.
    (site / "seaair_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    install = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps", "--no-index", str(wheel)],
                             capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stdout + install.stderr
    work = tmp / "elsewhere"
    work.mkdir()
    return {"wheel": wheel, "venv": venv, "site": site, "work": work}


def run(installed: dict[str, Path], *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(installed["venv"] / "bin" / args[0]), *args[1:]], capture_output=True, text=True,
                          cwd=installed["work"], env=env, timeout=timeout)


def test_the_wheel_holds_fmus_scenarios_systems_and_policies_under_one_import_name(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"seaair"}, tops  # no bare orchestrator / agents / reports in site-packages
    for model in ("Eddy", "USV", "UAV"):
        assert f"seaair/scenarios/systems/resources/{model}.fmu" in names
    for needed in ("seaair/scenarios/isotherm-paper.toml", "seaair/scenarios/systems/rendezvous.ssd",
                   "seaair/agents/pretrained/isotherm-paper-ddpg/policy.pt",
                   "seaair/agents/pretrained/rendezvous-eddy-maddpg/config.json", "seaair/orchestrator/master.py",
                   "seaair/reports/__init__.py", "seaair/cli.py"):
        assert needed in names, needed
    assert not any("training_state" in n or n.endswith(".c") for n in names)


def test_seaair_imports_from_the_installed_wheel_not_the_checkout(installed):
    proc = run(installed, "python", "-c", "import seaair, seaair.orchestrator.master as m; print(seaair.__file__); "
                                          "print(m.__file__); print(seaair.fmu_path('USV'))")
    assert proc.returncode == 0, proc.stderr
    for line in proc.stdout.split():
        assert Path(line).is_relative_to(installed["site"]), line
        assert not Path(line).is_relative_to(ROOT), line


def test_a_shipped_scenario_runs_with_a_shipped_policy_outside_the_checkout(installed):
    proc = run(installed, "seaair", "run", "isotherm-paper", "--policy", "isotherm-paper-ddpg", "--set",
               "duration=60", "--trace", "ip.mcap", "-q")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("ok: isotherm-paper, seed 1, policy isotherm-paper-ddpg")
    assert (installed["work"] / "ip.mcap").stat().st_size > 10_000


def test_check_and_the_demo_work_outside_the_checkout(installed):
    fmu = run(installed, "python", "-c", "import seaair; print(seaair.fmu_path('USV'))").stdout.strip()
    proc = run(installed, "seaair", "check", fmu, "--role", "usv")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "OK: USV.fmu can play 'usv'." in proc.stdout
    proc = run(installed, "seaair", "demo", "--duration", "1800", "--out", "demo")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "policy rendezvous-eddy-maddpg" in proc.stdout
    assert (installed["work"] / "demo" / "rendezvous-eddy.pdf").read_bytes().startswith(b"%PDF")
