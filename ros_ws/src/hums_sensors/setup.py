from glob import glob

from setuptools import find_packages, setup

package_name = 'hums_sensors'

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
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')),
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

        ],
    },
)
