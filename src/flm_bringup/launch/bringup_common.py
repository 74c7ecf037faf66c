"""What rig.launch.py and twin.launch.py share: launch arguments onto flm_bringup.bringup's
plan (the same plan `flm bringup` runs), each node required (flm_common.launch_rules: one
that ends stops the launch, one that ends non-zero makes `ros2 launch` exit 1) but the
vibration controller (``controller:=GAINS``), whose end the hub rides out on its own curve."""

import os
from pathlib import Path

from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    LogInfo,
    OpaqueFunction,
    SetEnvironmentVariable,
)
from launch.conditions import UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from flm_bringup.bringup import NO_DESCRIPTION, plan, robot_state_publisher_available
from flm_bringup.security_policy import enclave_path, security_enabled
from flm_common.launch_rules import required


def _typed(values):
    """The plan's command-line values as launch_ros parameters: true/false as booleans (as
    `-p name:=true` types them), the rest as given."""
    words = {"true": True, "false": False}
    return {k: words.get(v.lower(), v) if isinstance(v, str) else v for k, v in values.items()}


def description(kind):
    def nodes(context):
        config_dir = LaunchConfiguration("config_dir").perform(context)
        record = LaunchConfiguration("record").perform(context).lower() in ("1", "true")
        namespace = LaunchConfiguration("namespace").perform(context)
        # robot_state_publisher when installed: joint_states becomes TF
        described = robot_state_publisher_available()
        setup = LaunchConfiguration("setup").perform(context)
        controller = LaunchConfiguration("controller").perform(context)
        specs = plan(kind, LaunchConfiguration("bag").perform(context), record,
                     Path(config_dir) if config_dir else None, description=described,
                     setup=Path(setup) if setup else None,
                     controller=Path(controller) if controller else None)
        actions = [] if described else [LogInfo(msg=NO_DESCRIPTION)]
        return actions + [
            Node(package=s.package, executable=s.executable, name=s.executable,
                 namespace=namespace,
                 parameters=([str(s.params_file)] if s.params_file else [])
                 + ([_typed(s.parameters)] if s.parameters else []),
                 remappings=list(s.remaps.items()),
                 ros_arguments=(["--enclave", enclave_path(s.executable, namespace)]
                                if security_enabled(dict(os.environ)) else []),
                 # the vibration controller is not required: the hub falls back without it
                 on_exit=[required(s.executable)] if s.required else [], output="screen")
            for s in specs]

    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="flm"),
        DeclareLaunchArgument("config_dir", default_value="",
                              description="folder with hub_driver.yaml / daq.yaml / twin.yaml"),
        DeclareLaunchArgument("bag", default_value="", description="bag path (default: "
                              "bags/flm_<UTC time>)"),
        DeclareLaunchArgument("record", default_value="true"),
        DeclareLaunchArgument("setup", default_value="",
                              description="rig: the set-up file the recorder stores with every "
                              "bag (docs/setup.md)"),
        DeclareLaunchArgument("controller", default_value="",
                              description="a gain file of flm control design: run the "
                              "vibration_controller, the hub's moves controlled"),
        DeclareLaunchArgument("open_network", default_value="false",
                              description="true: let other hosts discover (and command) it"),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST",
                               condition=UnlessCondition(LaunchConfiguration("open_network"))),
        OpaqueFunction(function=nodes),
    ])
