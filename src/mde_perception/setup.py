from setuptools import find_packages, setup

PACKAGE = 'mde_perception'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['tasks/*.yaml', 'models/*.yaml', 'config/*.yaml', 'data/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MDE planner maintainers',
    maintainer_email='maintainers@mde-planner.org',
    license='Apache-2.0',
    entry_points={'console_scripts': ['perception = mde_perception.node:main',
                                    'calibration_publisher = mde_perception.calibration_publisher:main']},
)
