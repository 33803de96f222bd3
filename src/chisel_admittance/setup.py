from setuptools import find_packages, setup

try:  # a build dependency: builds the node's law kernel ahead of time (docs/design.md)
    from chisel_common.aot import build_py
    cmdclass = {'build_py': build_py('chisel_admittance.law_kernel')}
except ImportError:  # chisel_common not built yet (colcon list): nothing to build here
    cmdclass = {}

package_name = 'chisel_admittance'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    cmdclass=cmdclass,
    maintainer='Chisel force display maintainers',
    maintainer_email='maintainers@chisel-force-display.org',
    description=(
        'Conventional and 2 DOF admittance control laws with the phase-lead compensator, '
        'command limits and watchdog, and the admittance node.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'admittance = chisel_admittance.admittance_node:main',
        ],
    },
)
