
from setuptools import find_packages, setup

package_name = 'ispace_camera'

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
    maintainer='ispace developers',
    maintainer_email='dev@ispace.invalid',
    description='Overhead camera of the iSpace: simulated render or a real camera.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'ispace-camera = ispace_camera.camera_node:main',
        ],
        'ispace.commands': [
            'calibrate = ispace_camera.calibrate_cli:add_command',
        ],
    },
)
