from setuptools import find_packages, setup

package_name = 'ispace_evaluation'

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
    description='The measures and pictures of a run (no ROS): ideal path, path error, curvature, '
                'clearance, stalls; the overlay and error plots.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
)
