"""ament_python package mcap_recorder: a generic rosbag2-compatible MCAP recorder and bag tools"""

from setuptools import find_packages, setup

PACKAGE = "mcap_recorder"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["../../config/recorder.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swingup",
    maintainer_email="swingup@example.com",
    description="a generic rosbag2-compatible MCAP recorder and bag tools",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bag_recorder = mcap_recorder.recorder_node:main"
        ],
    },
)
