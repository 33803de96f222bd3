from setuptools import find_packages, setup

package_name = 'chisel_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Chisel force display maintainers',
    maintainer_email='maintainers@chisel-force-display.org',
    description=(
        'In-process simulator, rosbag2 MCAP recording and replay, analysis, and the '
        'chisel command line.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'chisel = chisel_bringup.cli:main',
            'recorder = chisel_bringup.recorder_node:main',
            'container = chisel_bringup.container:main',
        ],
    },
)
