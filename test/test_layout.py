"""The workspace is laid out so that `ros2 run <pkg> <exe>` works on a full ROS install.

`ros2 run` finds `<prefix>/lib/<pkg>/<exe>` where `<prefix>` comes from the ament
index; these tests resolve every executable exactly that way (against the
colcon install space the README's commands build).
"""

import os
import subprocess
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from catkin_pkg.package import parse_package

WORKSPACE = Path(__file__).resolve().parents[1]

EXECUTABLES = {
    'chisel_force_sensor': ['force_sensor'],
    'chisel_virtual_model': ['virtual_model'],
    'chisel_admittance': ['admittance'],
    'chisel_drive_sim': ['drive_sim'],
    'chisel_bag': ['recorder'],
    'chisel_analysis': [],
    'chisel_bringup': ['container', 'foxglove_bridge'],
    'chisel_cli': ['chisel'],
    'chisel_common': [],
}


@pytest.mark.parametrize('package', sorted(EXECUTABLES))
def test_package_xml_is_format_3_and_valid(package):
    pkg = parse_package(str(WORKSPACE / 'src' / package / 'package.xml'))
    pkg.validate()  # raises on what colcon would silently downgrade to plain Python
    assert pkg.package_format == 3
    assert pkg.get_build_type() == 'ament_python'


@pytest.mark.parametrize('package', sorted(EXECUTABLES))
def test_package_is_in_the_ament_index(package):
    prefix = Path(get_package_prefix(package))
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).is_file()
    assert (Path(get_package_share_directory(package)) / 'package.xml').is_file()


@pytest.mark.parametrize('package, exe', [(p, e) for p, es in EXECUTABLES.items() for e in es])
def test_executable_resolves_like_ros2_run(package, exe):
    path = Path(get_package_prefix(package)) / 'lib' / package / exe
    assert path.is_file() and os.access(path, os.X_OK), path


def test_chisel_command_runs_from_its_lib_path():
    exe = Path(get_package_prefix('chisel_cli')) / 'lib' / 'chisel_cli' / 'chisel'
    result = subprocess.run([str(exe), '--help'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    for sub in ('sim', 'analyze', 'info'):
        assert sub in result.stdout
