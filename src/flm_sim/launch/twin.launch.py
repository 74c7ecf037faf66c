"""The twin alone, in namespace /flm, with config/twin.yaml (lab PC: ros2 launch flm_sim
twin.launch.py; override with e.g. cable_pairs:=2). The twin with its recorder:
flm_analysis's twin.launch.py (or `flm bringup twin`)."""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from flm_common.launch_rules import required


def generate_launch_description():
    params = Path(get_package_share_directory("flm_sim")) / "config" / "twin.yaml"
    args = [DeclareLaunchArgument("namespace", default_value="flm"),
            DeclareLaunchArgument("cable_pairs", default_value="1"),
            DeclareLaunchArgument("payload_kg", default_value="0.18")]
    twin = Node(package="flm_sim", executable="twin", name="twin",
                namespace=LaunchConfiguration("namespace"),
                parameters=[str(params), {"cable_pairs": LaunchConfiguration("cable_pairs"),
                                          "payload_kg": LaunchConfiguration("payload_kg")}],
                # required (flm_common.launch_rules): ending non-zero makes ros2 launch exit 1
                on_exit=[required("twin")], output="screen")
    return LaunchDescription([*args, twin])
