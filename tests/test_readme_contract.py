"""The documents are the code's: the contract table (docs/contract.md) and every parameter table
(the node's page) are exactly what the code generates, the README holds exactly the two
fresh-machine commands, and every relative link of the README and docs/ leads to a file."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from flm_common import contract
from flm_common.resources import node_parameters

README = Path(__file__).resolve().parents[1] / "README.md"
DOCS = README.parent / "docs"


def test_readme_holds_the_generated_interface_table():
    assert contract.contract_markdown() in (DOCS / "contract.md").read_text(), (
        "docs/contract.md's interface table differs from flm_common/contract.py; paste "
        "`flm contract --markdown`")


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
    from flm_sim.twin.parameters import parameters_markdown

    assert parameters_markdown() in (DOCS / "twin.md").read_text()


def test_the_controller_parameters_are_listed():
    from flm_sim.control.node import parameters_markdown

    assert parameters_markdown() in (DOCS / "control.md").read_text()


def test_readme_lists_the_hub_driver_parameters():
    from flm_driver.hub_parameters import hub_driver_markdown

    assert hub_driver_markdown() in (DOCS / "hub_driver.md").read_text()


def test_the_shipped_hub_driver_yaml_holds_every_parameter_at_its_default():
    from flm_driver.hub_parameters import HUB_DRIVER

    path = README.parent / "src/flm_driver/config/hub_driver.yaml"
    values = node_parameters(path, "/flm/hub_driver")
    assert values == {p.name: p.file_default for p in HUB_DRIVER}


def test_readme_lists_the_daq_parameters_and_daq_yaml_holds_them():
    from flm_sensors.daq_settings import DAQ, daq_markdown

    assert daq_markdown() in (DOCS / "daq.md").read_text()
    path = README.parent / "src/flm_sensors/config/daq.yaml"
    values = node_parameters(path, "/flm/daq")
    assert values == {p.name: p.default for p in DAQ}


def test_readme_lists_the_recorder_and_replay_parameters():
    from flm_analysis.recorder_node import PARAMETERS as RECORDER
    from flm_analysis.replay_node import PARAMETERS as REPLAY
    from flm_common.parameter_table import parameters_markdown

    text = (DOCS / "bags.md").read_text()
    assert parameters_markdown(RECORDER) in text and parameters_markdown(REPLAY) in text


def test_readme_lists_the_compare_node_parameters():
    from flm_analysis.compare_node import PARAMETERS
    from flm_common.parameter_table import parameters_markdown

    assert parameters_markdown(PARAMETERS) in (DOCS / "bags.md").read_text()


def test_the_readme_is_a_short_way_in():
    assert len(README.read_text().splitlines()) <= 150


@pytest.mark.parametrize("page", [README, *sorted(DOCS.glob("*.md"))], ids=lambda p: p.name)
def test_every_relative_link_leads_to_a_file(page):
    """Markdown links and images ``[text](target)`` of the README and each docs page that are
    not a web address or an anchor of the page itself: the file exists, and an anchor after it
    is one of that file's headings (GitHub's slugs)."""
    import re

    def slugs(path):
        headings = re.findall(r"^#+ (.+)$", path.read_text(), flags=re.M)
        return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}

    broken = []
    for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
        if target.startswith(("http://", "https://", "mailto:", "#")):
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve()
        missing_anchor = anchor and resolved.suffix == ".md" and anchor not in slugs(resolved)
        if not resolved.exists() or missing_anchor:
            broken.append(target)
    assert not broken, f"{page.name}: {broken}"


def test_the_docs_and_code_cite_only_what_a_reader_can_open():
    """Sources are cited inside the repository (docs/sources.md, by section), never a tracker
    issue number a reader cannot open nor a file outside the repository (the project's shared
    facts folder: its facts are copied into docs/sources.md)."""
    import re

    root = README.parent
    pattern = re.compile(r"[Ii]ssue \d+|\.\./shared/(?:facts|seed)|docs/hardware facts")
    found = []
    for base in ("src", "docs", "tests", "benchmarks"):
        for path in sorted((root / base).rglob("*")):
            # the repository's own files: none under a hidden folder (a venv, a cache) or
            # npm's packages (benchmarks/view_client)
            hidden = any(part.startswith(".") or part == "node_modules"
                         for part in path.relative_to(root).parts)
            if path.suffix in (".py", ".md") and not hidden:
                for number, line in enumerate(path.read_text().splitlines(), 1):
                    if pattern.search(line) and path.name != "test_readme_contract.py":
                        found.append(f"{path.relative_to(root)}:{number}: {line.strip()}")
    assert not [f for f in found], "\n".join(found)
