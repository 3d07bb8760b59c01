"""The whole graph on a full ROS 2 Jazzy install: ``ros2 launch swingup_bringup
swingup.launch.py``. (Machines without launch use ``scripts/demo``, which starts the same
four nodes with the same parameter files; see scripts/lib/graph.py.)"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    sim_cfg = Path(get_package_share_directory("swingup_sim")) / "config"
    ctrl_cfg = Path(get_package_share_directory("swingup_controller")) / "config"
    sup_cfg = Path(get_package_share_directory("swingup_supervisor")) / "config"
    rec_cfg = Path(get_package_share_directory("mcap_recorder")) / "config"
    bar = str(sim_cfg / "bar.yaml")
    friction = LaunchConfiguration("friction")
    return LaunchDescription([
        DeclareLaunchArgument("friction", default_value="true",
                              description="torsional friction at the pivot"),
        Node(package="swingup_sim", executable="simulator",
             parameters=[bar, str(sim_cfg / "sim.yaml"), str(sim_cfg / "imperfections.yaml"),
                         {"sim.friction_enabled": friction}]),
        Node(package="swingup_controller", executable="controller",
             parameters=[bar, str(ctrl_cfg / "controller.yaml")]),
        Node(package="mcap_recorder", executable="bag_recorder",
             parameters=[str(rec_cfg / "recorder.yaml")]),
        Node(package="swingup_supervisor", executable="supervisor",
             parameters=[bar, str(sim_cfg / "sim.yaml"), str(ctrl_cfg / "controller.yaml"),
                         str(sup_cfg / "supervisor.yaml")]),
    ])
