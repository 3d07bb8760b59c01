"""ament_python package swingup_supervisor: the regrasp supervisor node and client"""

from setuptools import find_packages, setup

PACKAGE = "swingup_supervisor"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["../../config/supervisor.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swingup",
    maintainer_email="swingup@example.com",
    description="the regrasp supervisor node and client",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "supervisor = swingup_supervisor.supervisor_node:main",
            "regrasp = swingup_supervisor.regrasp_client:main"
        ],
    },
)
