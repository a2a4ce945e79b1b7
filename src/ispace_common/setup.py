
from setuptools import find_packages, setup

package_name = 'ispace_common'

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
    description='Shared iSpace conventions: conversions, QoS, parameters, markers.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        # the project's fixtures and test isolation, in every pytest run (make test, colcon test)
        'pytest11': ['ispace = ispace_common.pytest_plugin'],
        'console_scripts': [
            'ispace-lifecycle-manager = ispace_common.lifecycle_manager:main',
        ],
    },
)
