"""Scenario files written for a test: the shipped 2-link scenario, edited."""

from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "scenarios" / "two_link_singularity.yaml"
MODEL = ROOT / "assets" / "two_link.xml"


def edited_arm_scenario(tmp_path: Path, edit, name: str = "s.yaml") -> Path:
    """The 2-link scenario with ``edit(data)`` applied, written to tmp_path / name (its model
    path made absolute: the file lives elsewhere)."""
    data = yaml.safe_load(ARM.read_text())
    data["system"]["model"] = str(MODEL)
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path
