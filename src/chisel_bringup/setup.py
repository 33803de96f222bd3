import os
from pathlib import Path

from setuptools import find_packages, setup

package_name = 'chisel_bringup'

# The workspace's config/ (parameter file, scenarios, device files) stays at the
# workspace root, where users and docs name it; it is installed from there into
# share/chisel_bringup/config/ (docs/design.md, "Installed configuration").
# data_files takes paths relative to this directory (colcon runs setup.py here).
HERE = Path(__file__).resolve().parent
CONFIG = HERE.parent.parent / 'config'


def config_data_files():
    """Return ``(share/chisel_bringup/config/DIR, [files])`` for every directory of config/."""
    entries = []
    for directory in sorted([CONFIG] + [d for d in CONFIG.rglob('*') if d.is_dir()]):
        files = sorted(os.path.relpath(f, HERE) for f in directory.iterdir() if f.is_file())
        if files:
            share = Path('share', package_name, directory.relative_to(CONFIG.parent))
            entries.append((share.as_posix(), files))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The live view's Foxglove layout (README, "Watching a run live").
        ('share/' + package_name + '/foxglove', ['foxglove/chisel_layout.json']),
        *config_data_files(),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Chisel force display maintainers',
    maintainer_email='maintainers@chisel-force-display.org',
    description=(
        'What starts the chisel graph: the component container, the graph runner, two '
        'hosts over network namespaces, bench, floor and soak, and the installed config.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'container = chisel_bringup.container:main',
            'foxglove_bridge = chisel_bringup.foxglove_bridge:main',
        ],
    },
)
