from glob import glob

from setuptools import find_packages, setup

package_name = 'ispace_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/worlds', glob('worlds/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ispace developers',
    maintainer_email='dev@ispace.invalid',
    description='pymunk simulator of the iSpace floor with differential-drive UGVs.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'ispace-sim = ispace_sim.sim_node:main',
        ],
    },
)
