"""docs/CLI.md's command reference is the parser's own, and `smpc2rl docs cli` keeps it so."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from workbench.cli.docs import BEGIN, END, render_reference, with_reference
from workbench.cli.fields import DeprecatedAliases
from workbench.cli.main import build_parser, main

CLI_MD = Path(__file__).resolve().parents[3] / "docs" / "CLI.md"


def _sections(reference: str) -> dict[str, str]:
    """Each command's section of the reference, by the command's full name."""
    parts = re.split(r"^### `(smpc2rl [^`]+)`$", reference, flags=re.MULTILINE)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def _command_parsers(parser: argparse.ArgumentParser, name: str = "smpc2rl") -> dict[str, argparse.ArgumentParser]:
    found = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child, subparser in action.choices.items():
                found[f"{name} {child}"] = subparser
                found.update(_command_parsers(subparser, f"{name} {child}"))
    return found


def test_cli_md_holds_the_reference_the_parser_generates_today() -> None:
    current = CLI_MD.read_text()
    assert with_reference(current, render_reference(build_parser()), CLI_MD) == current, (
        "docs/CLI.md is out of date: run `smpc2rl docs cli` from the repository's root"
    )


def test_the_reference_lists_every_flag_of_every_command_and_its_old_spellings_as_deprecated() -> None:
    sections = _sections(render_reference(build_parser()))
    commands = _command_parsers(build_parser())
    assert sections.keys() == commands.keys()
    for name, parser in commands.items():
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.help is argparse.SUPPRESS:
                continue
            old = action.deprecated if isinstance(action, DeprecatedAliases) else frozenset()
            for option in set(action.option_strings) - old:
                assert f"`{option}" in sections[name], f"{name}: {option} missing"
            for option in old:
                assert f"deprecated: `{option}`" in sections[name], f"{name}: {option} not marked deprecated"
            if action.required and action.option_strings:
                row = next(line for line in sections[name].splitlines() if f"`{action.option_strings[0]}" in line)
                assert "**required**" in row
    tune = sections["smpc2rl tune"]
    assert "| `--budget` | `small`, `cpu`, `gpu` | `small` |" in tune  # its own budgets, not run-preset's
    train = sections["smpc2rl train"]
    dataset = next(line for line in train.splitlines() if line.startswith("| `--dataset "))
    assert "required" not in dataset


def test_docs_cli_check_fails_on_a_stale_file_and_a_rewrite_keeps_the_text_around_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "CLI.md"
    page.write_text(f"# Hand-written\n\nprose before\n\n{BEGIN}\nstale flags\n{END}\n\nprose after\n")
    assert main(["docs", "cli", "--check", "--out", str(page)]) == 1
    assert "is out of date: run `smpc2rl docs cli --out" in capsys.readouterr().err
    assert "stale flags" in page.read_text()
    assert main(["docs", "cli", "--out", str(page)]) == 0
    text = page.read_text()
    assert text.startswith("# Hand-written\n\nprose before\n\n") and text.endswith(f"{END}\n\nprose after\n")
    assert "stale flags" not in text and "### `smpc2rl plan`" in text
    assert main(["docs", "cli", "--check", "--out", str(page)]) == 0


def test_docs_cli_refuses_a_file_without_its_markers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    page = tmp_path / "CLI.md"
    page.write_text("# no markers\n")
    assert main(["docs", "cli", "--out", str(page)]) == 2
    assert "needs exactly one line" in capsys.readouterr().err
    assert page.read_text() == "# no markers\n"
