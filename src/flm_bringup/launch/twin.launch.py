"""The twin bringup for the lab PC: ros2 launch flm_bringup twin.launch.py [namespace:=flm]
[config_dir:=DIR] [bag:=PATH] [record:=true] [controller:=GAINS] [open_network:=false].
`flm bringup twin` runs the same plan in a venv."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from bringup_common import description


def generate_launch_description():
    return description("twin")
