from setuptools import find_packages, setup

PACKAGE = 'mde_estimators'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['mde_default/*', 'mde_default/tasks/*/*']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MDE planner maintainers',
    maintainer_email='maintainers@mde-planner.org',
    license='Apache-2.0',
    entry_points={'console_scripts': ['mde_service = mde_estimators.mde_service:main',
                                      'transition_recorder = mde_estimators.recorder_node:main']},
)
