"""Install path (b): a real colcon build puts the executables where `ros2 run` looks
and registers the package in the ament index."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ["pff"]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    work = tmp_path_factory.mktemp("colcon")
    src = work / "src" / "pff_ros"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "build", "install", "log",
                                                             "__pycache__", "*.egg-info", ".pytest_cache"))
    proc = subprocess.run([colcon, "build", "--base-paths", str(work / "src")], cwd=work,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return work / "install"


def installed_env(install):
    env = dict(os.environ)
    prefix = install / "pff_ros"
    env["AMENT_PREFIX_PATH"] = f"{prefix}:{env.get('AMENT_PREFIX_PATH', '')}".rstrip(":")
    site = next((prefix / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = f"{site}:{env.get('PYTHONPATH', '')}".rstrip(":")
    env.pop("PFF_ROS_CONFIG", None)
    return env, site


def test_ament_index_and_executables(colcon_install):
    env, site = installed_env(colcon_install)
    code = ("from ament_index_python.packages import get_package_prefix, get_package_share_directory;"
            "import pff_ros, pff_ros.core.library as lib;"
            "print(get_package_prefix('pff_ros'));print(get_package_share_directory('pff_ros'));"
            "print(pff_ros.__file__);print(lib.config_dir())")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd="/", capture_output=True, text=True,
                         check=True).stdout.split()
    prefix = colcon_install / "pff_ros"
    assert out[0] == str(prefix)
    assert out[1] == str(prefix / "share" / "pff_ros")
    assert out[2].startswith(str(site))  # the installed copy, not the source tree
    assert out[3] == str(prefix / "share" / "pff_ros" / "config")
    for exe in EXECUTABLES:
        path = prefix / "lib" / "pff_ros" / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    assert (prefix / "share" / "pff_ros" / "package.xml").is_file()
    assert (prefix / "share" / "pff_ros" / "config" / "parts.yaml").is_file()


def test_installed_cli_runs_from_the_install_tree(colcon_install, tmp_path):
    env, _ = installed_env(colcon_install)
    exe = colcon_install / "pff_ros" / "lib" / "pff_ros" / "pff"
    proc = subprocess.run([str(exe), "demo", "--starts", "2", "--json", "--output", str(tmp_path / "d.png")],
                          env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "d.png").stat().st_size > 10_000
