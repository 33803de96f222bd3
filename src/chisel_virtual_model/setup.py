from setuptools import find_packages, setup

try:  # a build dependency: builds the node's model kernel ahead of time (docs/design.md)
    from chisel_common.aot import build_py
    cmdclass = {'build_py': build_py('chisel_virtual_model.model_kernel')}
except ImportError:  # chisel_common not built yet (colcon list): nothing to build here
    cmdclass = {}

package_name = 'chisel_virtual_model'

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
        'Virtual model of the chiseling operation: low-pass filter, blow detector, '
        'supported object, Eq 14 switching, proper and modified models, and the '
        'virtual_model node.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'virtual_model = chisel_virtual_model.virtual_model_node:main',
        ],
    },
)
