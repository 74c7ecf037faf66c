"""The README's interface table is the contract: it must be exactly what the code uses."""

import json
import shutil
import subprocess
from pathlib import Path

from flm_common.resources import node_parameters

from flm_common import contract

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_holds_the_generated_interface_table():
    assert contract.contract_markdown() in README.read_text(), (
        "README's interface table differs from flm_driver/contract.py; paste `flm contract`")


def test_topic_names_are_relative_except_the_ros_wide_ones():
    for topic in contract.TOPICS:
        assert topic.name.startswith("/") == (topic.name in ("/diagnostics", "/clock")), \
            topic.name


def test_flm_contract_json_round_trips():
    out = subprocess.run([shutil.which("flm"), "contract", "--json"], capture_output=True,
                         text=True, check=True, timeout=60).stdout
    data = json.loads(out)
    assert data["joint"] == "hub_joint"
    assert [t["name"] for t in data["topics"]] == [t.name for t in contract.TOPICS]
    assert {s["srv_type"] for s in data["services"]} == {"std_srvs/srv/Trigger",
                                                         "std_srvs/srv/SetBool"}


def test_readme_has_exactly_the_two_fresh_machine_commands():
    text = README.read_text()
    section = text.split("## On a fresh machine", 1)[1].split("\n## ", 1)[0]
    commands = [line.strip() for line in section.splitlines() if line.startswith("    ")]
    assert commands == ["make demo", "make test"]


def test_readme_lists_the_twin_parameters():
    from flm_sim.twin_parameters import parameters_markdown

    assert parameters_markdown() in README.read_text()


def test_readme_lists_the_hub_driver_parameters():
    from flm_driver.hub_parameters import hub_driver_markdown

    assert hub_driver_markdown() in README.read_text()


def test_the_shipped_hub_driver_yaml_holds_every_parameter_at_its_default():
    from flm_driver.hub_parameters import HUB_DRIVER

    path = README.parent / "src/flm_driver/config/hub_driver.yaml"
    values = node_parameters(path, "/flm/hub_driver")
    assert values == {p.name: p.default for p in HUB_DRIVER}


def test_readme_lists_the_daq_parameters_and_daq_yaml_holds_them():
    from flm_sensors.daq_settings import DAQ, daq_markdown

    assert daq_markdown() in README.read_text()
    path = README.parent / "src/flm_sensors/config/daq.yaml"
    values = node_parameters(path, "/flm/daq")
    assert values == {p.name: p.default for p in DAQ}


def test_readme_lists_the_recorder_and_replay_parameters():
    from flm_common.parameter_table import parameters_markdown

    from flm_analysis.recorder_node import PARAMETERS as RECORDER
    from flm_analysis.replay_node import PARAMETERS as REPLAY

    text = README.read_text()
    assert parameters_markdown(RECORDER) in text and parameters_markdown(REPLAY) in text


def test_readme_lists_the_compare_node_parameters():
    from flm_common.parameter_table import parameters_markdown

    from flm_analysis.compare_node import PARAMETERS

    assert parameters_markdown(PARAMETERS) in README.read_text()
