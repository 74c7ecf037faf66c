"""RViz on the rig, the twin or a replayed bag (lab PC): ros2 launch flm_bringup view.launch.py
[with_description:=false]. The rig's and the twin's bringup already run robot_state_publisher
(when installed); beside a replay (ros2 run flm_analysis replay ...) pass
with_description:=true so that the replayed joint_states become TF."""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, LogInfo, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from flm_bringup.bringup import NO_DESCRIPTION, robot_state_publisher_available
from flm_common.robot_description import urdf


def _nodes(context):
    share = Path(get_package_share_directory("flm_bringup"))
    namespace = LaunchConfiguration("namespace").perform(context)
    actions = [Node(package="rviz2", executable="rviz2", name="rviz2",
                    arguments=["-d", str(share / "rviz" / "flm.rviz")], output="screen")]
    if LaunchConfiguration("with_description").perform(context).lower() in ("1", "true"):
        if robot_state_publisher_available():
            actions.append(Node(package="robot_state_publisher",
                                executable="robot_state_publisher", namespace=namespace,
                                parameters=[{"robot_description": urdf()}],
                                remappings=[("tf", "/tf"), ("tf_static", "/tf_static")],
                                output="screen"))
        else:
            actions.append(LogInfo(msg=NO_DESCRIPTION))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="flm"),
        DeclareLaunchArgument("with_description", default_value="false",
                              description="true: start robot_state_publisher here (beside a "
                                          "replay; the bringups start their own)"),
        OpaqueFunction(function=_nodes),
    ])
