"""Shipped presets are found by name from any folder; an existing file always wins."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.presets import InvalidPreset, find_preset, load_preset, shipped_presets_folder


def test_a_shipped_preset_is_found_by_name_with_or_without_its_folder_and_suffix(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    shipped = shipped_presets_folder() / "toy_push_cpu.json"
    for reference in ("toy_push_cpu", "toy_push_cpu.json", "presets/toy_push_cpu.json"):
        assert find_preset(reference) == shipped
    assert load_preset("toy_push_cpu").name == "toy_push_cpu"


def test_an_existing_file_wins_over_the_shipped_preset_of_its_name(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "presets").mkdir()
    own = tmp_path / "presets" / "toy_push_cpu.json"
    own.write_text((shipped_presets_folder() / "toy_push_default.json").read_text())
    assert find_preset("presets/toy_push_cpu.json") == Path("presets/toy_push_cpu.json")
    assert find_preset("elsewhere/toy_push_cpu.json") == Path("elsewhere/toy_push_cpu.json")  # a path, not a name


def test_an_unknown_name_lists_the_shipped_presets(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InvalidPreset, match=r"nope is neither a file nor a shipped preset; shipped: .*toy_push_cpu"):
        load_preset("nope")
