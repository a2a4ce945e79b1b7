from glob import glob

from setuptools import find_packages, setup

package_name = 'ispace_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/params', glob('params/*.yaml')),
        # colcon.pkg names it: `source install/setup.bash` puts `ispace` on PATH
        ('share/' + package_name + '/hook', ['hook/path.dsv']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ispace developers',
    maintainer_email='dev@ispace.invalid',
    description='System launcher, parameter files and the ispace command-line tool.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'ispace = ispace_bringup.cli:main',
            'ispace-group = ispace_bringup.group:main',
        ],
    },
)
