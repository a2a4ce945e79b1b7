from setuptools import find_packages, setup

package_name = 'ispace_console'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    # the page and its assets, served from the installed package (nothing from the internet)
    package_data={package_name: ['static/*', 'static/**/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='ispace developers',
    maintainer_email='dev@ispace.invalid',
    description="The operator's console in the browser: view, goals, link controls, stop-all.",
    license='Apache-2.0',
    extras_require={'test': ['pytest']},
    entry_points={
        'ispace.commands': [
            'console = ispace_console.cli:add_command',
        ],
    },
)
