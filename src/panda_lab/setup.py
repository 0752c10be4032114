from setuptools import find_packages, setup

PACKAGE = 'panda_lab'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: []},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MDE planner maintainers',
    maintainer_email='maintainers@mde-planner.org',
    license='Apache-2.0',
    entry_points={'console_scripts': ['lab = panda_lab.lab_node:main', 'franky_lab = panda_lab.franky_lab_node:main']},
)
