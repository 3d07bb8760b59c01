"""ament_python package swingup_studies: headless studies: sweep, robustness; bench, soak"""

from setuptools import find_packages, setup

PACKAGE = "swingup_studies"

setup(
    name=PACKAGE,
    version="0.2.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swingup",
    maintainer_email="swingup@example.com",
    description="headless studies: sweep, robustness; the bench and soak libraries",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [

        ],
    },
)
