"""Every package.xml declares what its package imports, and still parses as format 3.

Imports are read with ``ast`` from each package's modules (exec_depend), from
its tests (exec_depend or test_depend) and from its setup.py (build_depend:
a package that builds a kernel ahead of time imports chisel_common there; setuptools
itself comes with ament_python); each third-party or ROS import must map,
through the explicit table below, to a rosdep key the manifest declares. The
keys of mcap, python-control, rosbags and foxglove-sdk are pip keys (``python3-<name>-pip``),
see docs/design.md, "Package manifests".
"""

import ast
from pathlib import Path
import subprocess
import sys

from catkin_pkg.package import parse_package
import pytest

WORKSPACE = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (WORKSPACE / 'src').glob('*/package.xml'))

#: Top-level import name -> rosdep key. ROS packages are their own key.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'numba': 'python3-numba',
    'setuptools': 'python3-setuptools',
    'yaml': 'python3-yaml',
    'scipy': 'python3-scipy',
    'matplotlib': 'python3-matplotlib',
    'PIL': 'python3-pil',
    'pytest': 'python3-pytest',
    'mcap': 'python3-mcap-pip',
    'zstandard': 'python3-zstandard',
    'lz4': 'python3-lz4',
    'control': 'python3-control-pip',
    'rosbags': 'python3-rosbags-pip',
    'dask': 'python3-dask',
    'distributed': 'python3-distributed-pip',
    'foxglove': 'python3-foxglove-sdk-pip',
    'tornado': 'python3-tornado',
    'rclpy': 'rclpy',
    'ament_index_python': 'ament_index_python',
    'builtin_interfaces': 'builtin_interfaces',
    'geometry_msgs': 'geometry_msgs',
    'sensor_msgs': 'sensor_msgs',
    'diagnostic_msgs': 'diagnostic_msgs',
    'rosgraph_msgs': 'rosgraph_msgs',
    'rcl_interfaces': 'rcl_interfaces',
    'std_srvs': 'std_srvs',
}


def _imports(files):
    """Top-level names imported absolutely by ``files`` -> one file importing each."""
    found = {}
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], path.relative_to(WORKSPACE))
    return found


def _required(imports, own, local, workspace_packages):
    keys = {}
    for name, where in imports.items():
        if name in sys.stdlib_module_names or name == own or name in local:
            continue
        if name in workspace_packages:
            keys[name] = where
        elif name in ROSDEP_KEYS:
            keys[ROSDEP_KEYS[name]] = where
        else:
            pytest.fail(f'{where}: import {name!r} has no rosdep key in ROSDEP_KEYS')
    return keys


@pytest.mark.parametrize('package_dir', PACKAGES, ids=[p.name for p in PACKAGES])
def test_manifest_declares_every_import(package_dir):
    manifest = parse_package(package_dir / 'package.xml')
    assert manifest.package_format == 3
    assert manifest.name == package_dir.name
    assert manifest.get_build_type() == 'ament_python'
    exec_deps = {d.name for d in manifest.exec_depends}
    test_deps = {d.name for d in manifest.test_depends}
    names = {p.name for p in PACKAGES}
    code = _required(_imports((package_dir / package_dir.name).rglob('*.py')),
                     package_dir.name, set(), names)
    tests_dir = package_dir / 'test'
    local = {p.stem for p in tests_dir.glob('*.py')}
    tests = _required(_imports(tests_dir.glob('*.py')), package_dir.name, local, names)
    setup = _required({n: w for n, w in _imports([package_dir / 'setup.py']).items()
                       if n != 'setuptools'}, package_dir.name, set(), names)
    build_deps = {d.name for d in manifest.build_depends}
    missing = {k: str(w) for k, w in code.items() if k not in exec_deps}
    missing.update({k: str(w) for k, w in tests.items() if k not in exec_deps | test_deps})
    missing.update({k: str(w) for k, w in setup.items() if k not in build_deps})
    assert not missing, f'{package_dir.name}/package.xml lacks {missing}'
    unused = exec_deps - set(code)
    assert not unused, f'{package_dir.name}/package.xml declares unused {sorted(unused)}'


def test_colcon_sees_ament_python_packages():
    result = subprocess.run([sys.executable, '-m', 'colcon', 'list'], cwd=WORKSPACE,
                            capture_output=True, text=True, timeout=120, check=True)
    rows = dict(line.split('\t')[::2] for line in result.stdout.splitlines() if line)
    assert rows == {p.name: '(ros.ament_python)' for p in PACKAGES}
