from setuptools import find_packages, setup

package_name = 'chisel_drive_sim'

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
        'Servo drive simulator (Eq 8) per axis with velocity and travel limits, and the '
        'drive_sim node.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'drive_sim = chisel_drive_sim.drive_sim_node:main',
        ],
    },
)
