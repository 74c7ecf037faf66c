"""The rig bringup for the lab PC: ros2 launch flm_bringup rig.launch.py [namespace:=flm]
[config_dir:=DIR] [bag:=PATH] [record:=true] [setup:=FILE] [controller:=GAINS]
[open_network:=false].
`flm bringup rig` runs the same plan in a venv."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bringup_common import description


def generate_launch_description():
    return description("rig")
