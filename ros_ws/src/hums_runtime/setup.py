from glob import glob

from setuptools import find_packages, setup

package_name = 'hums_runtime'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # ament index marker, package.xml and params files go into the prefix (the venv), so
    # ament_index_python finds the share directory also for an editable install.
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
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
