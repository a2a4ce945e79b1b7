from setuptools import find_packages, setup

package_name = 'ispace_experiments'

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
    description="The paper's comparisons (ispace experiment), the GSM table's tuner "
                '(ispace gsm-tune) and many runs of the loop at once.',
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'ispace.commands': [
            'experiment = ispace_experiments.cli:add_experiment_command',
            'gsm-tune = ispace_experiments.gsm_tune:add_command',
        ],
    },
)
