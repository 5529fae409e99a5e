"""Every preset in presets/ loads, and is named after its file: a weight renamed or a
bound tightened in costs/ must not leave a shipped preset that no longer opens."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.presets import load_preset

SHIPPED = sorted((Path(__file__).resolve().parents[2] / "presets").glob("*.json"))


def test_presets_are_shipped() -> None:
    assert len(SHIPPED) >= 5


@pytest.mark.parametrize("path", SHIPPED, ids=[path.stem for path in SHIPPED])
def test_shipped_preset_loads_and_is_named_after_its_file(path: Path) -> None:
    assert load_preset(path).name == path.stem
