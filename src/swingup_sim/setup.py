"""ament_python package of the swing-up simulator: the coupled dynamics and the node.

The ROS parameter files live at the repository root (``config/``), shared by the packages;
they are installed into ``share/swingup_sim/config`` from paths relative to this file,
``../../config/*.yaml`` (colcon requires data_files to be relative). A plain build copies
them. ``--symlink-install`` runs setup.py in ``<build-base>/swingup_sim`` after mirroring
every data file there with a symlink at the same relative path; with the usual build base
(``build/`` at the repository root) that path is ``config/`` itself, so the installed
files link straight to the originals, and with another build base through one more link.
Both were checked with colcon 0.21 (``colcon build --packages-select swingup_sim``).
"""

from setuptools import find_packages, setup

PACKAGE = "swingup_sim"
# Its own files only: bar.yaml belongs to swingup_core (BarParams), the rest to their nodes.
CONFIG = ["../../config/sim.yaml", "../../config/imperfections.yaml"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", CONFIG),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="swingup",
    maintainer_email="swingup@example.com",
    description="Pinocchio simulation of a planar UR5 swinging a pinched bar, and its node",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            f"simulator = {PACKAGE}.simulator_node:main",
        ],
    },
)
