"""Packaging and layering: real ament_python packages, installed executables, pure cores, one-way deps."""
import re
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ocmpc_perception", "ocmpc_planner", "ocmpc_sim_bridge")
PURE_CORES = ["ocmpc_perception.camera_model", "ocmpc_perception.image_codec", "ocmpc_perception.pose_messages",
              "ocmpc_planner.push_envelope", "ocmpc_sim_bridge.cell_scene", "ocmpc_sim_bridge.push_cell",
              "ocmpc_sim_bridge.process_graph", "ocmpc_sim_bridge.bench_cell"]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_is_format_3_ament_python(pkg):
    package = parse_package(str(ROOT / "src" / pkg / "package.xml"))
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    assert (ROOT / "src" / pkg / "resource" / pkg).is_file()


def test_colcon_sees_three_ament_python_packages():
    colcon = Path(sys.executable).parent / "colcon"
    out = subprocess.run([str(colcon), "list"], cwd=ROOT / "ros_ws", capture_output=True, text=True, check=True).stdout
    found = dict(re.findall(r"^(\S+)\s+\S+\s+\((\S+)\)$", out, re.M))
    assert found == {pkg: "ros.ament_python" for pkg in PACKAGES}, out


def test_declared_console_scripts_are_installed():
    from ocmpc_sim_bridge.process_graph import resolve_executable

    for pkg in PACKAGES:
        setup = (ROOT / "src" / pkg / "setup.py").read_text()
        for exe in re.findall(r"'(\w+) = ", setup):
            assert resolve_executable(pkg, exe).is_file()


def test_cores_import_without_rclpy():
    code = ("import sys\n" + "".join(f"import {m}\n" for m in PURE_CORES)
            + "bad = [m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.')]\n"
            + "assert not bad, bad\n")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT,
                   env={"PYTHONPATH": ":".join(str(ROOT / "src" / p) for p in PACKAGES), "MUJOCO_GL": "egl",
                        "PATH": "/usr/bin:/bin"})


@pytest.mark.parametrize("pkg, forbidden", [("ocmpc_perception", ("ocmpc_planner", "ocmpc_sim_bridge")),
                                            ("ocmpc_planner", ("ocmpc_sim_bridge",))])
def test_dependencies_point_one_way(pkg, forbidden):
    for path in (ROOT / "src" / pkg / pkg).glob("*.py"):
        imports = re.findall(r"^\s*(?:from|import)\s+(\w+)", path.read_text(), re.M)
        assert not set(imports) & set(forbidden), f"{path.name} imports {set(imports) & set(forbidden)}"
