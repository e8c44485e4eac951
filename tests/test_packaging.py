"""The workspace is a real colcon workspace whose packages work from .venv without sourcing anything."""

from __future__ import annotations

import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import distribution, entry_points
from pathlib import Path

import pytest
from ament_index_python.packages import PackageNotFoundError, get_package_prefix

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.name for p in (ROOT / "src").iterdir() if (p / "package.xml").exists())
PYTHON_PACKAGES = [p for p in PACKAGES if (ROOT / "src" / p / "setup.py").exists()]
INTERFACE_PACKAGES = ("af_msgs", "tf2_msgs")
"""Message packages built by rosidl (tf2_msgs: the standard TF message, which has no PyPI wheel)."""
VENV_BIN = Path(sys.prefix) / "bin"


def package_xml(name: str) -> ET.Element:
    return ET.parse(ROOT / "src" / name / "package.xml").getroot()


def declared_dependencies(name: str) -> set[str]:
    root = package_xml(name)
    tags = ("depend", "exec_depend", "build_depend", "buildtool_depend")
    return {element.text for tag in tags for element in root.iter(tag)}


def test_layout_has_the_design_packages():
    for name in ("af_msgs", "tf2_msgs", "af_sim", "af_perception", "af_frame", "af_predictor", "af_experiment"):
        assert name in PACKAGES
    assert (ROOT / "ros2_ws" / "src").resolve() == (ROOT / "src").resolve()


@pytest.mark.parametrize("name", PACKAGES)
def test_package_xml_is_format_3_with_a_build_type(name):
    root = package_xml(name)
    assert root.get("format") == "3"
    assert root.findtext("name") == name
    build_type = root.find("export/build_type").text
    assert build_type == ("ament_cmake" if name in INTERFACE_PACKAGES else "ament_python")


def test_colcon_finds_every_package_with_its_type():
    listing = subprocess.run(
        [str(VENV_BIN / "colcon"), "list"], cwd=ROOT / "ros2_ws", capture_output=True, text=True, check=True
    ).stdout
    found = dict(line.split("\t")[0::2] for line in listing.splitlines())
    assert set(found) == set(PACKAGES)
    assert all(found[name] == "(ros.ament_cmake)" for name in INTERFACE_PACKAGES)
    assert all(found[name] == "(ros.ament_python)" for name in PYTHON_PACKAGES)


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_imports_are_declared_dependencies(name):
    """Every ROS package a Python package imports is in its package.xml (and is installed)."""
    imported = set()
    for path in (ROOT / "src" / name / name).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split(".")[0])
    ros_imports = set()
    for module in imported - {name}:
        try:
            get_package_prefix(module)
        except (PackageNotFoundError, ValueError):
            continue
        ros_imports.add(module)
    missing = ros_imports - declared_dependencies(name)
    assert not missing, f"{name} imports {sorted(missing)} without declaring them in package.xml"


FLOORS = (
    ("af_msgs", "tf2_msgs"),
    ("af_core",),
    ("af_bag", "af_sim", "af_frame"),
    ("af_perception", "af_predictor"),
    ("af_experiment",),
)
"""The packages as floors: a package may depend only on packages of lower floors (docs/architecture.md)."""


def test_packages_depend_only_on_lower_floors():
    floor_of = {name: level for level, names in enumerate(FLOORS) for name in names}
    assert set(floor_of) == set(PACKAGES), "every package has a floor"
    for name in PACKAGES:
        upward = sorted(d for d in declared_dependencies(name) if d in floor_of and floor_of[d] >= floor_of[name])
        assert not upward, f"{name} (floor {floor_of[name]}) depends on {upward} on its own floor or above"


@pytest.mark.parametrize("name", PACKAGES)
def test_declared_ros_dependencies_are_installed(name):
    for dependency in declared_dependencies(name):
        if dependency.startswith("python3-"):
            continue
        get_package_prefix(dependency)  # raises PackageNotFoundError when missing


def test_packages_import_without_sourcing():
    packages = "af_core, af_bag, af_sim, af_perception, af_frame, af_predictor, af_experiment"
    code = f"import af_msgs.msg, tf2_msgs.msg, {packages}"
    env = {"PATH": "/usr/bin:/bin", "HOME": str(Path.home())}  # nothing sourced, no ROS variables
    subprocess.run([sys.executable, "-c", code], env=env, check=True)


@pytest.mark.parametrize("name", PYTHON_PACKAGES)
def test_node_executables_are_installed_where_ros_expects_them(name):
    """Console scripts of node packages live in <prefix>/lib/<package>/, as ``ros2 run`` expects."""
    scripts = [ep.name for ep in distribution(name).entry_points if ep.group == "console_scripts"]
    directory = Path(sys.prefix) / "lib" / name if name != "af_core" else VENV_BIN
    for script in scripts:
        assert (directory / script).exists(), f"{name}: {script} missing in {directory}"


def test_af_help_lists_every_registered_subcommand():
    output = subprocess.run([str(VENV_BIN / "af"), "--help"], capture_output=True, text=True, check=True).stdout
    names = sorted(ep.name for ep in entry_points(group="af.commands"))
    assert {"env", "smoke"} <= set(names)
    for name in names:
        assert name in output


@pytest.mark.parametrize("name", sorted(ep.name for ep in entry_points(group="af.commands")))
def test_every_subcommand_has_help(name):
    result = subprocess.run([str(VENV_BIN / "af"), name, "--help"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert "usage: af " + name in result.stdout


def test_unknown_subcommand_is_a_usage_error():
    result = subprocess.run([str(VENV_BIN / "af"), "no-such-command"], capture_output=True, text=True)
    assert result.returncode == 2
    assert "invalid choice" in result.stderr


def test_setup_is_idempotent():
    setup = ["bash", str(ROOT / "tools" / "setup.sh")]
    subprocess.run(setup, capture_output=True, text=True, check=True)  # brings a stale environment up to date
    second = subprocess.run(setup, capture_output=True, text=True, check=True)
    assert "environment up to date" in second.stdout, second.stdout


def test_wrong_parameter_type_is_a_start_up_error(processes):
    """A node given a parameter override of the wrong type exits 2 with one line, no traceback."""
    from af_core.processes import wait_until

    proc = processes.start(
        "transformer",
        [str(Path(sys.prefix) / "lib" / "af_frame" / "transformer_node"), "--ros-args", "-p", "vicinity:=1"],
    )
    assert wait_until(lambda: not proc.running(), timeout=60)
    assert proc.popen.returncode == 2, proc.log_tail()
    assert "Traceback" not in proc.log_tail() and "vicinity" in proc.log_tail()
