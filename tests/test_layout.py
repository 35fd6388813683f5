"""The house: each package has one job, the core libraries stay free of ROS, every package
declares what it imports, and no module or package outgrows its place (read from the source)."""
import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOMAIN_PACKAGES = ("ctr_sim", "ctr_estimator", "ctr_controller")
PYTHON_PACKAGES = DOMAIN_PACKAGES + ("ctr_graph", "ctr_bringup", "ctr_tools")
#: What a core module may not import: ROS, message packages, and the layers built on the core.
FORBIDDEN_IN_CORE = {"rclpy", "rosidl_parser", "rosidl_runtime_py", "builtin_interfaces",
                     "std_msgs", "sensor_msgs", "geometry_msgs", "nav_msgs", "rosgraph_msgs",
                     "std_srvs", "rcl_interfaces", "ctr_interfaces", "diagnostic_msgs",
                     "visualization_msgs", "tf2_msgs", "ctr_graph", "ctr_bringup", "ctr_tools"}
#: Python import name -> the package.xml dependency that provides it.
DEPENDENCY_OF = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
                 "matplotlib": "python3-matplotlib", "tqdm": "python3-tqdm",
                 "numba": "python3-numba", "rosbags": "rosbags",
                 "mpl_toolkits": "python3-matplotlib",
                 "rosidl_parser": "rosidl_parser", "rosidl_runtime_py": "rosidl_runtime_py",
                 "foxglove": "foxglove-sdk", "websockets": "python3-websockets"}
#: Run only in a scratch venv of their own (the peer comparisons of the bench), never imported here.
PEERS = {"pyctr"}
MAX_MODULE_LINES = 450
MAX_PACKAGE_SHARE = 0.35


def tracked_python_files():
    listing = subprocess.run(["git", "ls-files", "*.py"], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.split()
    return [ROOT / name for name in listing if not name.startswith("tests/")]


def imported_roots(path):
    """Top-level names of every module ``path`` imports, at any depth (lazy imports too)."""
    roots = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            roots.add(node.module.split(".")[0])
    return roots


def package_modules(package):
    return sorted((ROOT / package / package).rglob("*.py"))


def is_core(path):
    return not path.name.endswith("_node.py")


@pytest.mark.parametrize("package", DOMAIN_PACKAGES)
def test_core_modules_import_no_ros(package):
    offenders = {str(path.relative_to(ROOT)): sorted(imported_roots(path) & FORBIDDEN_IN_CORE)
                 for path in package_modules(package) if is_core(path)}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_mechanics_flows_one_way():
    """sim <- estimator <- controller: a lower package never imports a higher one."""
    above = {"ctr_sim": {"ctr_estimator", "ctr_controller"}, "ctr_estimator": {"ctr_controller"},
             "ctr_graph": {"ctr_estimator", "ctr_controller", "ctr_bringup", "ctr_tools"},
             "ctr_bringup": {"ctr_tools"}}
    for package, forbidden in above.items():
        for path in package_modules(package):
            assert not imported_roots(path) & forbidden, path


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_package_declares_what_it_imports(package):
    xml = ET.parse(ROOT / package / "package.xml").getroot()
    declared = {element.text for tag in ("depend", "exec_depend")
                for element in xml.iter(tag)}
    installed = {p for p in PYTHON_PACKAGES} | {"ctr_interfaces"}
    needed = set()
    for path in package_modules(package):
        for root in imported_roots(path):
            if root == package or root in sys.stdlib_module_names or root in PEERS:
                continue
            needed.add(DEPENDENCY_OF.get(root, root))
    assert needed - declared - {package} == set(), f"{package}/package.xml lacks these"
    assert installed >= {d for d in declared if d.startswith("ctr_")}


def test_no_module_is_too_long_and_no_package_too_large():
    lines = {path: len(path.read_text(encoding="utf-8").splitlines())
             for path in tracked_python_files()}
    assert {str(p.relative_to(ROOT)): n for p, n in lines.items() if n > MAX_MODULE_LINES} == {}
    total = sum(lines.values())
    shares = {}
    for path, count in lines.items():
        top = path.relative_to(ROOT).parts[0]
        shares[top] = shares.get(top, 0) + count / total
    assert {top: round(share, 3) for top, share in shares.items()
            if share > MAX_PACKAGE_SHARE} == {}


def test_every_new_package_is_in_the_workspace_and_the_readme():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    for package in PYTHON_PACKAGES + ("ctr_interfaces", "tf2_msgs"):
        link = ROOT / "ros2_ws" / "src" / package
        assert link.is_symlink() and link.resolve() == (ROOT / package).resolve(), package
        assert f"`{package}/`" in readme, package
