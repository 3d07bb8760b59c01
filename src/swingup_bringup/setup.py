"""ament_python package swingup_bringup: the launch file of the whole graph"""

from setuptools import find_packages, setup

PACKAGE = "swingup_bringup"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/swingup.launch.py"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swingup",
    maintainer_email="swingup@example.com",
    description="the launch file of the whole graph",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [

        ],
    },
)
