"""The README stays a front page, its links work, and every command the docs name exists."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [
    ROOT / "README.md",
    ROOT / "CONTRIBUTING.md",
    *sorted((ROOT / "docs").rglob("*.md")),
    *sorted((ROOT / "models").glob("*.md")),
]


def console_scripts() -> set[tuple[str, str]]:
    found = set()
    for setup in (ROOT / "src").glob("*/setup.py"):
        found |= {(setup.parent.name, exe) for exe in re.findall(r"'(\w+) = ", setup.read_text())}
    return found


def test_readme_is_at_most_150_lines_and_links_every_docs_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    linked = set(re.findall(r"\]\((docs/[\w.]+\.md)\)", text))
    pages = {f"docs/{p.name}" for p in (ROOT / "docs").glob("*.md")} - {"docs/results_notes.md"}
    assert pages <= linked, f"docs pages not linked from the README: {sorted(pages - linked)}"


def test_every_relative_link_resolves():
    broken = []
    for page in PAGES:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if not re.match(r"\w+://", target) and not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert not broken, "\n".join(broken)


def test_every_ros2_run_command_in_the_docs_and_the_makefile_exists():
    scripts = console_scripts()
    texts = {p.relative_to(ROOT): p.read_text() for p in PAGES + [ROOT / "Makefile"]}
    missing = [
        f"{name}: {pkg} {exe}"
        for name, text in texts.items()
        for pkg, exe in re.findall(r"(?:ros2 run|ros2run|\$\(RUN\)) (ocmpc_\w+) (\w+)", text)
        if (pkg, exe) not in scripts
    ]
    assert not missing, "\n".join(missing)


def test_every_launch_file_the_docs_name_is_in_its_package():
    missing = [
        f"{pkg} {name}"
        for page in PAGES
        for pkg, name in re.findall(
            r"ros2 launch (ocmpc_\w+) ([\w.]+\.launch\.py)", page.read_text()
        )
        if not (ROOT / "src" / pkg / "launch" / name).is_file()
    ]
    assert not missing, missing


def test_the_foxglove_layout_shows_topics_the_live_view_serves():
    """Every topic the shipped layout names is one live_view relays (a renamed topic would leave
    a panel empty without a word)."""
    import json

    from ocmpc_bringup.live_view_node import COMPRESSED, NOT_RELAYED
    from ocmpc_core import topics

    served = {topics.resolved(t, "/") for t in topics.GRAPH_TOPICS if t not in NOT_RELAYED}
    served.add(topics.resolved(COMPRESSED, "/"))
    text = json.dumps(json.loads((ROOT / "docs" / "foxglove_layout.json").read_text()))
    named = set(re.findall(r'"(/[a-z_/]+?)(?:[.\[][^"]*)?"', text))
    assert named and named <= served, sorted(named - served)


def _code(text: str) -> list[str]:
    """The commands a page shows: its inline code spans and the lines of its fenced blocks."""
    blocks = re.findall(r"```[^\n]*\n(.*?)```", text, re.S)
    inline = re.sub(r"```.*?```", "", text, flags=re.S)
    return [line for b in blocks for line in b.splitlines()] + re.findall(r"`([^`\n]+)`", inline)


def _make_targets() -> set[str]:
    return set(re.findall(r"^([a-z][a-z0-9-]*):", (ROOT / "Makefile").read_text(), re.M))


def test_make_help_lists_every_target_one_line_each():
    import subprocess

    out = subprocess.run(["make", "-s", "help"], cwd=ROOT, capture_output=True, text=True,
                         timeout=60, check=True).stdout
    listed = [line.split()[0] for line in out.splitlines() if line.strip()]
    phony = set(re.search(r"^\.PHONY: (.*)$", (ROOT / "Makefile").read_text(), re.M)
                .group(1).split()) - {"all"}
    assert len(listed) == len(set(listed)) and set(listed) == phony, sorted(
        set(listed) ^ phony)
    assert all(len(line.split(None, 1)) == 2 for line in out.splitlines() if line.strip())


def test_every_make_target_the_docs_show_exists():
    targets = _make_targets()
    missing = [f"{page.relative_to(ROOT)}: make {t}" for page in PAGES
               for line in _code(page.read_text())
               for t in re.findall(r"(?:^|[;&|]\s*|\s)make ([a-z][\w-]*)", " " + line)
               if t not in targets]
    assert not missing, "\n".join(missing)


def _declared_parameters() -> dict[str, set[str]]:
    """node -> its parameters, from the generated reference (itself checked against the nodes
    by test_node_reference_graph.py)."""
    text = (ROOT / "docs/reference/nodes.md").read_text()
    out = {}
    for name, section in re.findall(r"^## `(\w+)`[^\n]*\n(.*?)(?=^## |\Z)", text, re.S | re.M):
        out[name] = set(re.findall(r"^\| `(\w+)` \|", section, re.M))
    return out


def test_every_parameter_the_docs_set_on_a_node_is_one_it_declares():
    declared = _declared_parameters()
    wrong = []
    for page in PAGES:
        for line in _code(page.read_text()):
            for exe, rest in re.findall(r"(?:ros2 run|ros2run) ocmpc_\w+ (\w+)(.*)", line):
                if exe not in declared:
                    continue  # a command, not a node (benchmark, collect, ...)
                wrong += [f"{page.relative_to(ROOT)}: {exe} -p {p}" for p in
                          re.findall(r"-p (\w+):=", rest) if p not in declared[exe]]
    assert not wrong, "\n".join(wrong)


def test_every_launch_argument_the_docs_pass_is_declared():
    import runpy

    wrong = []
    for page in PAGES:
        for line in _code(page.read_text()):
            for pkg, name, rest in re.findall(
                    r"ros2 launch (ocmpc_\w+) ([\w.]+\.launch\.py)(.*)", line):
                path = ROOT / "src" / pkg / "launch" / name
                if not path.is_file():
                    continue  # test_every_launch_file_the_docs_name_is_in_its_package says so
                arguments = runpy.run_path(str(path))["ARGUMENTS"]
                wrong += [f"{page.relative_to(ROOT)}: {name} {a}:=" for a in
                          re.findall(r"(?:^|\s)(\w+):=", rest) if a not in arguments]
    assert not wrong, "\n".join(wrong)
