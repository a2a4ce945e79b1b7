from setuptools import find_packages, setup

package_name = 'ispace_foxglove'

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
    description='A Foxglove WebSocket server on the loop: its topics as ros2msg/cdr channels, '
                'the guidance field as an image, and goals published from Foxglove.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'ispace.commands': [
            'foxglove = ispace_foxglove.cli:add_command',
        ],
    },
)
