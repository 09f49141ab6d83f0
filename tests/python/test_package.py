"""The client as a user installs it: ``pip install`` from a copy of the
checkout into a fresh venv that sees Debian's grpcio and protobuf, with no
package index (the build generates the stubs from proto/); then the example
planner from that venv against a live semmapd. ``semmap.__version__`` is
semmapd's."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from support import REPO

EXAMPLE = REPO / "clients" / "python" / "examples" / "goto_cup.py"


def copy_of_checkout(target: Path) -> Path:
    """What `pip install ./clients/python` reads: the package, proto/ and the version's CMakeLists.txt."""
    shutil.copytree(REPO / "clients" / "python", target / "clients" / "python",
                    ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    shutil.copytree(REPO / "proto", target / "proto")
    shutil.copy(REPO / "CMakeLists.txt", target / "CMakeLists.txt")
    return target / "clients" / "python"


def test_pip_installs_the_client_into_a_fresh_venv_and_the_example_planner_runs(
        server, sample_map, semmapd_binary, tmp_path):
    package = copy_of_checkout(tmp_path / "checkout")
    venv = tmp_path / "venv"
    subprocess.run(["/usr/bin/python3", "-m", "venv", "--system-site-packages", str(venv)], check=True, timeout=120)
    env = {name: value for name, value in os.environ.items() if name != "PYTHONPATH"}  # not the build tree's
    installed = subprocess.run([str(venv / "bin" / "pip"), "install", "--no-build-isolation", "--no-index",
                                str(package)], capture_output=True, text=True, timeout=300, env=env)
    assert installed.returncode == 0, installed.stdout + installed.stderr

    python = str(venv / "bin" / "python")
    probe = subprocess.run([python, "-c", "import semmap; print(semmap.__version__); print(semmap.__file__)"],
                           capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path)
    assert probe.returncode == 0, probe.stderr
    version, location = probe.stdout.split()
    assert Path(location).is_relative_to(venv), f"semmap was imported from {location}, not the venv"
    semmapd = subprocess.run([semmapd_binary, "--version"], capture_output=True, text=True, timeout=60)
    assert semmapd.stdout.split()[:2] == ["semmapd", version], (semmapd.stdout, version)

    planned = subprocess.run([python, str(EXAMPLE), "--server", server.address, "--map", sample_map.map, "--json"],
                             capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert planned.returncode == 0, planned.stderr
    goal = json.loads(planned.stdout)["goal"]
    assert goal["frame"] == "map" and {"x", "y", "yaw_rad"} <= set(goal)
