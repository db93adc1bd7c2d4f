"""Install path (b): a real colcon build puts the executables where `ros2 run` looks
and registers the package in the ament index."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ["pff", "planner_node", "field_compiler_node", "array_sim_node", "pff_bringup"]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = shutil.which("colcon") or str(Path(sys.executable).with_name("colcon"))
    work = tmp_path_factory.mktemp("colcon")
    src = work / "src" / "pff_ros"
    shutil.copytree(
        ROOT,
        src,
        ignore=shutil.ignore_patterns(
            ".venv",
            ".git",
            "build",
            "install",
            "log",
            "__pycache__",
            "*.egg-info",
            ".pytest_cache",
        ),
    )
    proc = subprocess.run(
        [colcon, "build", "--base-paths", str(work / "src")],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=600,
    )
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


@pytest.mark.slow
def test_ament_index_and_executables(colcon_install):
    env, site = installed_env(colcon_install)
    code = (
        "from ament_index_python.packages import get_package_prefix, get_package_share_directory;"
        "import pff_ros, pff_ros.core.geometry.library as lib;"
        "print(get_package_prefix('pff_ros'));print(get_package_share_directory('pff_ros'));"
        "print(pff_ros.__file__);print(lib.config_dir())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd="/", capture_output=True, text=True, check=True
    ).stdout.split()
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


@pytest.mark.slow
def test_installed_cli_runs_from_the_install_tree(colcon_install, tmp_path):
    env, _ = installed_env(colcon_install)
    exe = colcon_install / "pff_ros" / "lib" / "pff_ros" / "pff"
    proc = subprocess.run(
        [str(exe), "demo", "--starts", "2", "--json", "--output", str(tmp_path / "d.png")],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "d.png").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.ros
def test_installed_node_starts_and_answers_a_service(colcon_install):
    """Start the installed array_sim_node (the file `ros2 run pff_ros array_sim_node`
    runs) and call its ~/reset from a separate client with its own Context."""
    import signal

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    env, _ = installed_env(colcon_install)
    exe = colcon_install / "pff_ros" / "lib" / "pff_ros" / "array_sim_node"
    proc = subprocess.Popen(
        [str(exe)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("package_test_client", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        client = node.create_client(Trigger, "/pff_array/reset")
        assert client.wait_for_service(timeout_sec=30.0), (
            "installed array_sim_node never offered ~/reset"
        )
        fut = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(fut, timeout_sec=30.0)
        assert fut.done() and fut.result().success and "parts placed at" in fut.result().message
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out


@pytest.mark.ros
def test_launch_file_is_installed_and_names_real_executables_and_parameters(colcon_install):
    """`launch` is not installable here: the installed launch file is parsed, and every
    executable, node name, launch argument and parameter it names is checked against the
    package (console scripts, the nodes' declared parameters, the installed YAML)."""
    import ast
    import importlib.metadata  # noqa: F401  (the entry points come from setup.py)
    import re

    share = colcon_install / "pff_ros" / "share" / "pff_ros"
    launch = share / "launch" / "pff.launch.py"
    assert launch.is_file()
    tree = ast.parse(launch.read_text())
    args = {c.args[0].value for c in ast.walk(tree) if isinstance(c, ast.Call)
            and getattr(c.func, "id", None) == "DeclareLaunchArgument"}
    assert {"use_sim_time", "device", "part"} <= args
    nodes = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", None) == "Node":
            kw = {k.arg: k.value for k in call.keywords}
            dicts = [d for d in kw["parameters"].elts if isinstance(d, ast.Dict)]
            params = [k.value for d in dicts for k in d.keys]
            nodes[kw["executable"].value] = (kw["name"].value, params)
    setup = (ROOT / "setup.py").read_text()
    scripts = set(re.findall(r'"(\w+) = pff_ros', setup))
    assert set(nodes) == {"planner_node", "field_compiler_node", "array_sim_node"} <= scripts
    for exe in nodes:
        assert (colcon_install / "pff_ros" / "lib" / "pff_ros" / exe).is_file()
    assert "pff_ros.yaml" in launch.read_text() and (share / "config" / "pff_ros.yaml").is_file()

    import rclpy

    from pff_ros.nodes.array_sim_node import ArraySimNode
    from pff_ros.nodes.field_compiler_node import FieldCompilerNode
    from pff_ros.nodes.planner_node import PlannerNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    made = []
    try:
        for exe, cls in (("planner_node", PlannerNode), ("field_compiler_node", FieldCompilerNode),
                         ("array_sim_node", ArraySimNode)):
            node = cls(context=ctx)
            made.append(node)
            name, params = nodes[exe]
            assert node.get_name() == name
            for p in params:
                assert node.has_parameter(p), (exe, p)
    finally:
        for node in made:
            node.destroy_node()
        rclpy.shutdown(context=ctx)
