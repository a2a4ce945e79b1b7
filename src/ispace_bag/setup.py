from setuptools import find_packages, setup

package_name = 'ispace_bag'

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
    description='rosbag2 bags on the rosbags library: record, replay and bag info (ispace record, '
                'ispace replay, ispace bag), the recorder and player nodes.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'ispace.commands': [
            'bag = ispace_bag.cli:add_bag_command',
            'record = ispace_bag.cli:add_record_command',
            'replay = ispace_bag.cli:add_replay_command',
        ],
    },
)
