"""Shared test helper: the robot description with a `faults:` section, written where a test can pass it as a file."""

from __future__ import annotations

import yaml

from spider.paths import DEFAULT_DESCRIPTION


def description_with(tmp_path, faults, name):
    """models/spider.yaml with ``faults`` (entries as in the description; none: the nominal robot) as tmp_path/name.yaml."""
    raw = yaml.safe_load(DEFAULT_DESCRIPTION.read_text())
    if faults:
        raw["faults"] = faults
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path
