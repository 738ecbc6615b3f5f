"""ROS 2 parameter files (`--params-file`) of the ocmpc graph: written with each parameter's
description as a comment, read back for checks. No rclpy here (`params_dump` asks the nodes).

Sections are keyed `/**/<node>` so a file applies to a node in any namespace (`/cell_a/planner`
too). rcl applies the file and then each later `-p name:=value`, so the graph helpers pass the
file first and their own overrides after it.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import yaml

# what rclpy declares on every node by itself: not the graph's to configure
IMPLICIT = ("use_sim_time", "start_type_description_service")
QOS_PREFIX = "qos_overrides."


class ParamsFileError(ValueError):
    """A parameter file that cannot be read as ROS 2 parameters; the message names the file."""


@dataclass(frozen=True)
class Parameter:
    name: str
    value: object
    description: str = ""


def _value_yaml(value: object) -> str:
    """One value as YAML on one line (a scalar's document end marker dropped)."""
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).split("\n...")[0].strip()


def render(sections: dict[str, list[Parameter]], header: str) -> str:
    """The YAML text: `header` (comment lines), then per node its parameters in order, each under
    its description (wrapped comments)."""
    lines = [f"# {line}".rstrip() for line in header.strip().splitlines()]
    for node, params in sections.items():
        lines += ["", f"/**/{node}:", "  ros__parameters:"]
        for p in params:
            for chunk in _wrap((p.description or "").strip(), 92):
                lines.append(f"    # {chunk}")
            lines.append(f"    {p.name}: {_value_yaml(p.value)}")
    return "\n".join(lines) + "\n"


def _wrap(text: str, width: int) -> list[str]:
    return textwrap.wrap(text, width) if text else []


def load(path: Path | str) -> dict[str, dict[str, object]]:
    """node name (the `/**/` or namespace prefix removed) -> {parameter: value}."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ParamsFileError(f"{path}: not a readable YAML file: {exc}") from exc
    out: dict[str, dict[str, object]] = {}
    for key, section in data.items():
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ParamsFileError(f"{path}: section '{key}' has no ros__parameters")
        out[str(key).rsplit("/", 1)[-1]] = dict(section["ros__parameters"] or {})
    return out


