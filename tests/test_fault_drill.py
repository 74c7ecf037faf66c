"""The fault drill: the fault tables of the docs (docs/daq.md's lasers, docs/hub_driver.md's
servo, docs/faults.md) name, row by row, the tests that inject each fault through
the emulators and check what the row says. This holds the tables and the tests to each other:
every test a row names exists and carries the ``fault_drill`` mark (``make drill`` runs them),
and every test with the mark is named by a row. The drill's figures are the named tests' own."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEST_DIRS = [ROOT / "tests", *sorted(ROOT.glob("src/*/test"))]


def _fault_rows() -> list[tuple[str, list[tuple[str, str]]]]:
    """(fault, [(test file, test function)]) of every README table whose last column is test."""
    rows = []
    in_table = False
    for line in "\n".join(path.read_text() for path in [ROOT / "README.md",
                                                        *sorted((ROOT / "docs").glob("*.md"))]
                          ).splitlines():
        if line.startswith("| fault |"):
            in_table = line.rstrip().endswith("| test |")
            continue
        if not line.startswith("|"):
            in_table = False
            continue
        if in_table and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows.append((cells[0], re.findall(r"`([\w.]+\.py)::(\w+)`", cells[-1])))
    return rows


def _marked_tests() -> dict[tuple[str, str], bool]:
    """Every test function of the suite: (file name, function) -> whether it is marked."""
    out = {}
    for directory in TEST_DIRS:
        for file in directory.glob("test_*.py"):
            for node in ast.parse(file.read_text()).body:
                if isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
                    marks = {ast.unparse(d) for d in node.decorator_list}
                    out[(file.name, node.name)] = "pytest.mark.fault_drill" in marks
    return out


def test_every_fault_row_names_tests_that_exist_and_are_in_the_drill():
    rows = _fault_rows()
    assert len(rows) >= 16, rows  # the lasers' 4 and the 12 others
    tests = _marked_tests()
    for fault, named in rows:
        assert named, f"the fault {fault!r} names no test"
        for key in named:
            assert key in tests, f"{fault!r}: no test {key}"
            assert tests[key], f"{fault!r}: {key} lacks @pytest.mark.fault_drill"


def test_every_test_in_the_drill_is_a_row_of_the_tables():
    named = {key for _, keys in _fault_rows() for key in keys}
    marked = {key for key, is_marked in _marked_tests().items() if is_marked}
    assert marked == named
