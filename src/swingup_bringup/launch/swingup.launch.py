"""The whole graph on a full ROS 2 Jazzy install: ``ros2 launch swingup_bringup
swingup.launch.py [friction:=false] [ideal_arm:=true] [ideal_gripper:=true] [control_dt:=0.002]
[true_bar:=FILE]``.

Every node, its package, executable and parameter files come from the one table,
``swingup_bringup.nodes`` (which ``scripts/demo`` and ``scripts/<node>`` read too, through
scripts/lib/graph.py); each file comes from the share directory of the package that owns it.
``friction:=false`` is the table's ``friction_off`` profile: the simulator without kinetic
friction *and* the controller on the paper's bare law, as ``scripts/demo --friction off``.
``ideal_arm:=true`` is its ``ideal_arm`` profile: the paper's ideal arm, no URDF limits in
the simulator (``sim.limits: none``) *and* the controller's law and planner that ignore them
(``controller.arm_limits: none``), as ``scripts/demo --ideal-arm``. ``control_dt:=0.002``
runs the whole graph at 500 Hz (the simulator's ``sim.control_dt`` and the controller's
``controller.control_period_s`` together, ``nodes.rate_overrides``), as
``scripts/demo --control-dt 0.002``. ``ideal_gripper:=true``
is its ``ideal_gripper`` profile: the paper's instant gripper force in the simulator
(``sim.gripper: ideal``) *and* a controller that plans for no lag and no delay, as
``scripts/demo --ideal-gripper``. ``recorder:=dds`` records with the stand-alone
``bag_recorder`` (a DDS reader of every topic) instead of the recorder the simulator hosts
by default (``record_in_process``), as ``scripts/demo --recorder dds``; ``recorder:=off``
records nothing. ``free_running:=true`` is the table's ``free_running`` profile, as
``scripts/demo --free-running``.
``true_bar:=FILE`` gives the simulator alone a bar file
after its bar.yaml (the "unknown bar": the controller and supervisor keep bar.yaml), as
``scripts/demo --true-bar FILE``; the file is checked first (``nodes.check_true_bar``).
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from swingup_bringup.nodes import (
    CONFIG_OWNER,
    NODES,
    arm_profiles,
    free_running_profiles,
    friction_profiles,
    graph_nodes,
    gripper_profiles,
    overrides,
    rate_overrides,
    recorder_profiles,
    true_bar_files,
)


def _config(file: str) -> str:
    return str(Path(get_package_share_directory(CONFIG_OWNER[file])) / "config" / file)


def _nodes(context, *_args, **_kwargs) -> list:
    profiles = (*friction_profiles(LaunchConfiguration("friction").perform(context)),
                *arm_profiles(LaunchConfiguration("ideal_arm").perform(context)),
                *gripper_profiles(LaunchConfiguration("ideal_gripper").perform(context)))
    recorder = LaunchConfiguration("recorder").perform(context)
    profiles = (*profiles, *recorder_profiles(recorder),
                *free_running_profiles(LaunchConfiguration("free_running").perform(context)))
    true_bar = LaunchConfiguration("true_bar").perform(context)
    actions = []
    for name in graph_nodes(recorder):
        spec = NODES[name]
        parameters: list = [*(_config(f) for f in spec.files), *true_bar_files(name, true_bar)]
        extra = {**overrides(name, profiles),
                 **rate_overrides(name, LaunchConfiguration("control_dt").perform(context))}
        if extra:
            parameters.append(extra)
        actions.append(Node(package=spec.package, executable=spec.executable, name=name,
                            parameters=parameters, output="screen"))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("friction", default_value="true",
                              description="kinetic torsional friction at the pivot; false "
                                          "also runs the controller's bare law (eq. 15)"),
        DeclareLaunchArgument("ideal_arm", default_value="false",
                              description="true: the paper's ideal arm, no UR5 URDF limits "
                                          "in the simulator (sim.limits none) and the "
                                          "controller's unlimited law and planner "
                                          "(controller.arm_limits none)"),
        DeclareLaunchArgument("control_dt", default_value="",
                              description="control period of the whole graph, s (0.002: "
                                          "500 Hz, 0.008: 125 Hz); empty: the shipped 1 ms"),
        DeclareLaunchArgument("ideal_gripper", default_value="false",
                              description="true: the paper's instant gripper force in the "
                                          "simulator (sim.gripper ideal) and a controller "
                                          "that plans for no gripper lag or delay"),
        DeclareLaunchArgument("recorder", default_value="in_process",
                              description="in_process: the simulator hosts the bag "
                                          "recorder (no DDS reader of its 1 kHz topics); "
                                          "dds: the stand-alone bag_recorder process; off"),
        DeclareLaunchArgument("free_running", default_value="false",
                              description="true: the simulator runs in real time holding the "
                                          "last command, the controller answers the newest "
                                          "state behind the EKF (issue 14); false: lockstep"),
        DeclareLaunchArgument("true_bar", default_value="",
                              description="a bar parameter file (config/bar.yaml's layout) "
                                          "for the simulator only: the true bar the "
                                          "controller does not know; empty: bar.yaml"),
        OpaqueFunction(function=_nodes),
    ])
