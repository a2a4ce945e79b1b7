from setuptools import find_packages, setup

package_name = 'ispace_zenoh'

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
    description='The links over Zenoh: a bridge putting ROS topics as raw CDR on '
                'ispace/<site>/<ugv>/<topic> keys and republishing them on the far side, '
                'with TLS and its certificates.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'ispace-bridge = ispace_zenoh.bridge_node:main',
            'ispace-zenoh-router = ispace_zenoh.router:main',
        ],
        'ispace.splits': [
            'netns = ispace_zenoh.split_runner:run_split',
        ],
        'ispace.commands': [
            'certs = ispace_zenoh.certs_cli:add_command',
            'nc = ispace_zenoh.deploy_cli:add_nc_command',
            'site = ispace_zenoh.deploy_cli:add_site_command',
        ],
    },
)
