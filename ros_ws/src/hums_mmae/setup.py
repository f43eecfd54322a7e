from glob import glob

from setuptools import find_packages, setup

package_name = 'hums_mmae'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # ament index marker, package.xml and params files go into the prefix (the venv), so
    # ament_index_python finds the share directory also for an editable install.
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    package_data={package_name: ['data/*.yaml']},
    install_requires=['setuptools'],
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
