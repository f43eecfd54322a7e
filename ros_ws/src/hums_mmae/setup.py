from glob import glob

from setuptools import find_packages, setup

package_name = 'hums_mmae'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # the share files (ament index marker, package.xml, params files) that `colcon build` installs
    # and environment.package_share finds; `pip install -e` installs no data_files, so
    # scripts/build_interfaces.sh links them into the project venv's share/ instead.
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        # the shipped calibration of `make demo` (package://hums_mmae/calibrations/...)
        ('share/' + package_name + '/calibrations', glob('calibrations/*')),
        # the launch script (launch/ links to ros_ws/launch), found by hums_mmae.tools.fly
        ('share/' + package_name + '/launch', glob('launch/*.py')),
        # `hums` on PATH in a sourced overlay: runs lib/hums_mmae/hums (the console script)
        ('bin', ['bin/hums']),
    ],
    package_data={package_name: ['data/*.yaml']},
    install_requires=['setuptools'],
    # `colcon test` runs pytest on a package that declares it (setup.cfg [tool:pytest] says what)
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='HUMS team',
    maintainer_email='hums@example.invalid',
    description=open('package.xml').read().split('<description>')[1].split('</description>')[0],
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hums = hums_mmae.cli:main',
            'mmae_node = hums_mmae.nodes.mmae_node:main',
            'ground_station_node = hums_mmae.nodes.ground_station_node:main',
            'recorder = hums_mmae.tools.recorder:main',
        ],
    },
)
