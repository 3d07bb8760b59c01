"""ament_python package swingup_core: the shared pure model and the node plumbing"""

from setuptools import find_packages, setup

PACKAGE = "swingup_core"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # bar.yaml is the home of BarParams' defaults (swingup_core.params.shipped); relative
        # to this file as swingup_sim's setup.py explains.
        (f"share/{PACKAGE}/config", ["../../config/bar.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swingup",
    maintainer_email="swingup@example.com",
    description="the shared pure model and the node plumbing",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [

        ],
    },
)
