"""The README stays a front page, its links work, and every command the docs name exists."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = [
    ROOT / "README.md",
    ROOT / "CONTRIBUTING.md",
    *sorted((ROOT / "docs").glob("*.md")),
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
