"""Packaging and layering: real ament_python packages, installed executables, one-way dependencies,
pure cores without rclpy, no private imports across modules and no import cycles.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
# Each package and the ocmpc packages it may import: evaluation -> bringup -> sim_bridge / planner
# -> training / recording / sawyer / perception -> models -> core (the design's DAG; nothing
# imports evaluation, only evaluation bringup).
ALLOWED = {
    "ocmpc_core": set(),
    # every network and its config, weights I/O (no rclpy)
    "ocmpc_models": {"ocmpc_core"},
    "ocmpc_perception": {"ocmpc_core", "ocmpc_models"},
    "ocmpc_planner": {"ocmpc_core", "ocmpc_models", "ocmpc_perception"},
    # every trainer, from datasets (no rclpy)
    "ocmpc_training": {"ocmpc_core", "ocmpc_models"},
    "ocmpc_sawyer": {"ocmpc_core"},
    # learning from the cell: random pushes, recording, bags, import (runs on the real cell)
    "ocmpc_recording": {"ocmpc_core", "ocmpc_perception"},
    "ocmpc_sim_bridge": {"ocmpc_core", "ocmpc_perception", "ocmpc_sawyer", "ocmpc_recording"},
    "ocmpc_bringup": {"ocmpc_core", "ocmpc_perception", "ocmpc_planner", "ocmpc_sim_bridge",
                      "ocmpc_recording"},
    # evaluation on top: its graph runs (graph_demos) start the graph through bringup
    "ocmpc_evaluation": {
        "ocmpc_core",
        "ocmpc_models",
        "ocmpc_perception",
        "ocmpc_planner",
        "ocmpc_training",
        "ocmpc_sim_bridge",
        "ocmpc_sawyer",
        "ocmpc_recording",
        "ocmpc_bringup",
    },
}
PACKAGES = tuple(ALLOWED)
# Modules that talk to rclpy by design: nodes, action servers, the QoS profiles, the node
# runtime, parameter helpers (topic names are plain strings: `topics` is not one of them).
ROS_MODULES = re.compile(r"(_node|_server|\.qos|\.node_runtime|_parameters)$")


def project_modules() -> dict[str, Path]:
    """'pkg.module' -> file, for every module of every package."""
    return {
        ".".join((pkg, *path.relative_to(ROOT / "src" / pkg / pkg).with_suffix("").parts)): path
        for pkg in PACKAGES
        for path in sorted((ROOT / "src" / pkg / pkg).rglob("*.py"))
        if path.stem != "__init__" and "__pycache__" not in path.parts
    }


MODULES = project_modules()


def imports_of(name: str, path: Path, top_level_only: bool = False) -> list[tuple[str, list[str]]]:
    """(imported module, imported names) for every import in the file; relative imports
    resolved.
    """
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = []
    for node in nodes:
        if isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            parent = name.split(".")[:-node.level] if node.level else []  # relative: resolved
            base = (".".join(parent) + ("." + node.module if node.module else "")
                    if node.level else node.module)
            names = [a.name for a in node.names]
            if f"{base}.{names[0]}" in MODULES:  # `from pkg import module`
                found += [(f"{base}.{n}", []) for n in names]
            else:
                found.append((base, names))
    return found


def test_every_package_is_listed_and_every_module_is_in_one():
    assert {p.name for p in (ROOT / "src").iterdir() if (p / "package.xml").is_file()} == set(
        PACKAGES
    )
    assert len(MODULES) > 40


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_is_format_3_ament_python_and_declares_what_it_imports(pkg):
    package = parse_package(str(ROOT / "src" / pkg / "package.xml"))
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    assert (ROOT / "src" / pkg / "resource" / pkg).is_file()
    declared = {d.name for d in package.exec_depends}
    used = {
        m.split(".")[0]
        for name, path in MODULES.items()
        if name.startswith(pkg + ".")
        for m, _ in imports_of(name, path)
    } & set(PACKAGES) - {pkg}
    assert used <= declared, f"{pkg} imports {sorted(used - declared)} without an exec_depend"
    # the ROS packages it imports are rosdep keys too (tf2_msgs, control_msgs, ...: an apt
    # install resolves them with `rosdep install --from-paths src`)
    ros = {
        m.split(".")[0]
        for name, path in MODULES.items()
        if name.startswith(pkg + ".")
        for m, _ in imports_of(name, path)
    }
    ros = {m for m in ros if m.endswith(("_msgs", "_srvs", "_interfaces")) or m == "rclpy"}
    assert ros <= declared, f"{pkg} imports {sorted(ros - declared)} without an exec_depend"


def test_colcon_sees_every_package_as_ament_python():
    colcon = Path(sys.executable).parent / "colcon"
    out = subprocess.run(
        [str(colcon), "list"], cwd=ROOT / "ros_ws", capture_output=True, text=True, check=True
    ).stdout
    found = dict(re.findall(r"^(\S+)\s+\S+\s+\((\S+)\)$", out, re.M))
    assert found == {pkg: "ros.ament_python" for pkg in PACKAGES}, out


def test_declared_console_scripts_are_installed():
    from ocmpc_bringup.process_graph import resolve_executable

    for pkg in PACKAGES:
        setup = (ROOT / "src" / pkg / "setup.py").read_text()
        for exe in re.findall(r"'(\w+) = ", setup):
            assert resolve_executable(pkg, exe).is_file()


@pytest.mark.parametrize("pkg", PACKAGES)
def test_dependencies_point_one_way(pkg):
    for name, path in MODULES.items():
        if name.startswith(pkg + "."):
            used = {m.split(".")[0] for m, _ in imports_of(name, path)} & set(PACKAGES) - {pkg}
            assert used <= ALLOWED[pkg], f"{name} imports {sorted(used - ALLOWED[pkg])}"


def test_no_module_imports_a_private_name_of_another():
    files = {**MODULES, **{f"tests.{p.stem}": p for p in (ROOT / "tests").glob("*.py")}}
    bad = []
    for name, path in files.items():
        tree = ast.parse(path.read_text())
        # local name -> project module, for `import pkg.mod as x` / `from pkg import mod`
        aliases = {}
        for module, names in imports_of(name, path):
            if module in MODULES:
                bad += [f"{name}: from {module} import {n}" for n in names if n.startswith("_")]
                aliases[module.split(".")[-1]] = module
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
                and aliases[node.value.id] != name
            ):
                bad.append(f"{name}: {aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(bad)


def test_no_import_cycles_between_modules():
    """Every import counts, also those inside functions (a lazy import hides a cycle, it does not
    remove it).
    """
    graph = {
        name: {m for m, _ in imports_of(name, path) if m in MODULES and m != name}
        for name, path in MODULES.items()
    }
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt) :] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if nxt not in state:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name)


def pure_modules() -> list[str]:
    return [name for name in MODULES if not ROS_MODULES.search(name)]


def test_pure_modules_do_not_reach_rclpy_through_module_level_imports():
    """Static: follow top-level imports through the project; no chain from a pure module reaches
    rclpy.
    """
    top = {
        name: [m for m, _ in imports_of(name, path, top_level_only=True)]
        for name, path in MODULES.items()
    }
    for start in pure_modules():
        seen, todo = {start: [start]}, [start]
        while todo:
            current = todo.pop()
            for m in top[current]:
                assert not (m == "rclpy" or m.startswith("rclpy.")), (
                    "pure module reaches rclpy: " + " -> ".join(seen[current] + [m])
                )
                if m in MODULES and m not in seen:
                    seen[m] = seen[current] + [m]
                    todo.append(m)


def test_pure_modules_import_without_rclpy():
    """Dynamic: import every pure module in one fresh interpreter; rclpy must not be loaded.
    Message packages come from the environment (the interface packages built here, tf2_msgs and
    control_msgs, from their install prefix)."""
    import control_msgs
    import tf2_msgs

    interfaces = [str(Path(m.__file__).resolve().parents[1]) for m in (control_msgs, tf2_msgs)]
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in pure_modules())
        + "bad = [m for m in sys.modules if m == 'rclpy' or m.startswith('rclpy.')]\n"
        + "assert not bad, bad\n"
    )
    subprocess.run(
        [sys.executable, "-c", code],
        check=True,
        cwd=ROOT,
        env={
            "PYTHONPATH": ":".join([*(str(ROOT / "src" / p) for p in PACKAGES), *interfaces]),
            "MUJOCO_GL": "egl",
            "PATH": "/usr/bin:/bin",
        },
    )


def test_the_planner_node_stays_plumbing():
    """The episode logic lives in ocmpc_planner.episode; the node only converts and publishes
    (and logs: the background compile, the first push's latency, the wait for its executor and
    the hold while it is away, its /diagnostics entry and its runtime CEM parameters; 150 lines
    before those)."""
    node = MODULES["ocmpc_planner.planner_node"]
    assert len(node.read_text().splitlines()) <= 215
    imported = {m for m, _ in imports_of("ocmpc_planner.planner_node", node)}
    assert "ocmpc_planner.episode" in imported



def test_every_package_is_on_the_test_path_and_first_party_to_the_linter():
    """pytest.ini's pythonpath and ruff.toml's first-party list name every package under src/."""
    import configparser
    import tomllib

    packages = {p.name for p in (ROOT / "src").iterdir() if (p / "package.xml").exists()}
    ini = configparser.ConfigParser()
    ini.read(ROOT / "pytest.ini")
    on_path = {Path(p).name for p in ini["pytest"]["pythonpath"].split()}
    ruff = tomllib.loads((ROOT / "ruff.toml").read_text())
    first_party = set(ruff["lint"]["isort"]["known-first-party"])
    assert packages - on_path == set(), "missing from pytest.ini's pythonpath"
    assert packages - first_party == set(), "missing from ruff.toml's known-first-party"


@pytest.mark.slow
def test_a_workspace_of_src_alone_installs_the_weights_and_the_planner_finds_them(tmp_path):
    """What a cell does: copy src/ into a fresh workspace, colcon build, `ros2 run ocmpc_planner
    planner` from a directory without models/: the node loads its weights from its share/. The
    interface packages an apt install has (tf2_msgs) come from the environment: here the main
    workspace's tf2_msgs prefix stands in for /opt/ros/jazzy."""
    import os
    import shutil
    import time

    import tf2_msgs

    underlay = Path(tf2_msgs.__file__).resolve().parents[4]  # <prefix>/lib/pythonX/site-packages
    assert (underlay / "share" / "tf2_msgs" / "package.bash").is_file(), underlay

    ws = tmp_path / "ws"
    shutil.copytree(ROOT / "src", ws / "src", symlinks=True)
    env = {k: v for k, v in os.environ.items()
           if k not in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH")}
    build = subprocess.run([str(Path(sys.executable).parent / "colcon"), "build",
                            "--packages-up-to", "ocmpc_planner"], cwd=ws, env=env,
                           capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-2000:] + build.stderr[-2000:]
    share = ws / "install" / "ocmpc_planner" / "share" / "ocmpc_planner" / "models"
    assert (share / "forward_in.safetensors").is_file() and (share / "forward_in.md").is_file()
    assert (ws / "install" / "ocmpc_perception" / "share" / "ocmpc_perception" / "models"
            / "correction.safetensors").is_file()
    from ocmpc_bringup.process_graph import isolated_ros_env, release_ros_domain

    run_env = isolated_ros_env()
    for k in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH"):
        run_env.pop(k, None)
    log = tmp_path / "planner.log"
    cwd = tmp_path / "elsewhere"
    cwd.mkdir()
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            ["bash", "-c", f"source {underlay}/share/tf2_msgs/package.bash && "
             f"source {ws}/install/setup.bash && exec "
             f"{ws}/install/ocmpc_planner/lib/ocmpc_planner/planner --ros-args -p compile:=false"],
            cwd=cwd, env=run_env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and "planner ready" not in log.read_text() \
                and proc.poll() is None:
            time.sleep(0.2)
        assert "planner ready" in log.read_text(), log.read_text()[-2000:]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
        proc.wait()
        release_ros_domain(int(run_env["ROS_DOMAIN_ID"]))


def test_one_licence_for_every_package_and_its_text_at_the_root():
    licences = {parse_package(p).licenses[0] for p in (ROOT / "src").glob("*/package.xml")}
    setups = {re.search(r"license='([^']+)'", p.read_text()).group(1)
              for p in (ROOT / "src").glob("*/setup.py")}
    assert licences == setups == {"Apache-2.0"}
    text = " ".join((ROOT / "LICENSE").read_text().split())
    assert text.startswith("Apache License Version 2.0, January 2004")
