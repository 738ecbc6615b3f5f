"""docs/reference/nodes.md is what the nodes declare: every node is started with its defaults
and asked (parameters with types, defaults, ranges, whether a set is taken while it runs;
topics with types and QoS; services; actions; /diagnostics entries), and the page rendered from
that must be the committed one."""

import difflib
from pathlib import Path

import pytest

from ocmpc_bringup.node_reference import NodeFacts, ParameterFacts, collect, render

pytestmark = pytest.mark.graph

PAGE = Path(__file__).resolve().parents[1] / "docs/reference/nodes.md"


def test_the_reference_page_is_what_the_running_nodes_declare(tmp_path):
    text = render(collect(tmp_path))
    committed = PAGE.read_text()
    diff = "".join(difflib.unified_diff(committed.splitlines(True), text.splitlines(True),
                                        "committed", "the nodes", n=1))
    assert text == committed, (
        "docs/reference/nodes.md differs from what the nodes declare; regenerate it with "
        "`ros2 run ocmpc_bringup node_reference --out docs/reference/nodes.md`:\n" + diff[:3000])


def test_a_parameter_row_says_type_default_range_and_when_it_is_taken():
    node = NodeFacts("n", "p", [ParameterFacts("rate_hz", "double", 2.0, "0 … 30", False,
                                               "how often | per second")],
                     {"Publishes": [("/x", "std_msgs/msg/String", "reliable, volatile")]},
                     ["n"])
    text = render([node])
    row = "| `rate_hz` | double | `2.0` | 0 … 30 | no (read at start) | how often / per second |"
    assert row in text
    assert "- `/x` (std_msgs/msg/String, reliable, volatile)" in text
    assert "`/diagnostics` entries: `n`" in text
