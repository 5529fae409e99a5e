"""Every `smpc2rl ...` command line the docs show parses with the real parser.

Commands are collected from fenced code blocks (each shell command whose program is
`smpc2rl`, after any prefix such as `nice -n 10` or `.venv/bin/`) and from inline code
spans that start with `smpc2rl `, in README.md, presets/README.md, docs/*.md and the
reports under docs/reports/. Placeholders (`<task>`, `PRESET`, `N_e`, `$OUT`, `...`) are
filled with a value the flag or positional they stand for accepts, and an optional part
(`[--seed 1]`) is given; nothing runs, the command is only parsed. A command fails on a
parse error, on an old (deprecated) spelling of a flag, or on a flag spelled by an
abbreviation argparse happens to accept. A span that only names a command (`smpc2rl
tune`) must name a real one. The reference between docs/CLI.md's generated markers is
the parser itself and is left out.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

from workbench.cli.docs import BEGIN, END
from workbench.cli.fields import DeprecatedAliases
from workbench.cli.main import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted(
    {
        ROOT / "README.md",
        ROOT / "presets" / "README.md",
        *(ROOT / "docs").glob("*.md"),
        *(ROOT / "docs" / "reports").rglob("*.md"),
    }
)
PARSER = build_parser()

_FENCE = re.compile(r"^\s*(```|~~~)")
_SPAN = re.compile(r"`([^`]+)`")
_ANGLED = re.compile(r"<[^<>\n]*>")  # `<task>`, `<10, 20, 30>`: one placeholder each
_OPTIONAL = re.compile(r"\[([^\[\]\n]*)\]")  # `[--seed 1]`, `[--rollout-iterations 10 | 4]`
_PLACEHOLDER = re.compile(r"^(FILLED|[A-Z][A-Z0-9]*(_[A-Za-z0-9]+)*|\$\{?\w+\}?|\.\.\.)$")
_OPERATORS = {"&&", "||", ";", "|", "&", "(", ")", "{", "}"}


@dataclass(frozen=True)
class DocCommand:
    where: str  # file:line
    text: str  # as the doc shows it
    words: list[str]  # after `smpc2rl`, placeholders not yet filled


def _concrete(text: str) -> str:
    """`text` with each placeholder in angle brackets made one word, and each optional part
    `[...]` given (its first alternative where it offers several)."""
    text = _ANGLED.sub("FILLED", text)
    while _OPTIONAL.search(text):
        text = _OPTIONAL.sub(lambda match: match.group(1).split(" | ")[0], text)
    return text


def _code_block_commands(path: Path, lines: list[tuple[int, str]]) -> list[DocCommand]:
    """Commands in one fenced block: shell lines, `\\` continuations joined."""
    found: list[DocCommand] = []
    joined: list[tuple[int, str]] = []
    for number, line in lines:
        if joined and joined[-1][1].endswith("\\"):
            joined[-1] = (joined[-1][0], joined[-1][1][:-1] + " " + line)
        else:
            joined.append((number, line))
    for number, line in joined:
        if "smpc2rl" not in line:
            continue
        lexer = shlex.shlex(_concrete(line), posix=True, punctuation_chars=True)
        lexer.whitespace_split = True
        try:
            tokens = list(lexer)
        except ValueError:  # not shell (a Python or layout block)
            continue
        command: list[str] = []
        for token in [*tokens, ";"]:
            if token not in _OPERATORS:
                command.append(token)
                continue
            # after any prefix (`VAR=x`, `nice -n 10`, `.venv/bin/`)
            words = list(itertools.dropwhile(lambda word: Path(word).name != "smpc2rl", command))
            if words:
                found.append(DocCommand(f"{path.relative_to(ROOT)}:{number}", " ".join(command), words[1:]))
            command = []
    return found


def _inline_commands(path: Path, text: str, first_line: int) -> list[DocCommand]:
    """Inline spans that start with `smpc2rl `, also when they wrap across lines."""
    found = []
    for match in _SPAN.finditer(text):
        span = " ".join(match.group(1).replace("\\|", "|").split())
        if not span.startswith("smpc2rl "):
            continue
        number = first_line + text.count("\n", 0, match.start())
        try:
            words = shlex.split(_concrete(span))
        except ValueError as error:
            words = [f"<unsplittable: {error}>"]
        found.append(DocCommand(f"{path.relative_to(ROOT)}:{number}", span, words[1:]))
    return found


def doc_commands(path: Path) -> list[DocCommand]:
    """Every command `path` shows, outside docs/CLI.md's generated reference."""
    found: list[DocCommand] = []
    prose: list[tuple[int, str]] = []
    block: list[tuple[int, str]] | None = None
    generated = False
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if line.strip() in (BEGIN, END):
            generated = line.strip() == BEGIN
            continue
        if generated:
            continue
        if _FENCE.match(line):
            if block is None:
                block = []
            else:
                found += _code_block_commands(path, block)
                block = None
            continue
        if block is not None:
            block.append((number, line))
        else:
            prose.append((number, line))
    paragraph: list[tuple[int, str]] = []
    for number, line in [*prose, (0, "")]:
        if line.strip():
            paragraph.append((number, line))
            continue
        if paragraph:
            found += _inline_commands(path, "\n".join(text for _, text in paragraph), paragraph[0][0])
        paragraph = []
    return found


def _plausible(action: argparse.Action, allowed: dict[str, tuple[str, ...]]) -> str:
    """A value `action` accepts, to stand in for a placeholder."""
    if action.choices:
        return next(iter(action.choices))
    if action.dest in allowed:
        return next(iter(allowed[action.dest]))
    if action.type in (None, str, Path):
        return "runs/example"
    for candidate in ("2", "0.5"):
        with contextlib.suppress(argparse.ArgumentTypeError, ValueError, TypeError):
            action.type(candidate)
            return candidate
    raise AssertionError(f"no stand-in value for {action.dest}: teach _plausible one")


def fill(words: list[str]) -> tuple[list[str], list[str]]:
    """(the words with placeholders filled, the problems seen: old or abbreviated flags)."""
    parser, filled, problems = PARSER, [], []
    positionals = [action for action in parser._actions if not action.option_strings]
    pending: argparse.Action | None = None  # the option whose value comes next
    for word in words:
        allowed = parser.get_default("allowed") or {}
        if pending is not None:
            filled.append(_plausible(pending, allowed) if _PLACEHOLDER.match(word) else word)
            pending = None
            continue
        if word.startswith("-") and len(word) > 1 and not re.match(r"^-\d", word):
            option, equals, value = word.partition("=")
            action = parser._option_string_actions.get(option)
            if action is None:
                problems.append(f"{option}: not a flag of `{parser.prog}` (spell flags out in full)")
            elif isinstance(action, DeprecatedAliases) and option in action.deprecated:
                problems.append(f"{option} is the old spelling of {action.option_strings[0]}")
            if equals and action is not None and _PLACEHOLDER.match(value):
                word = f"{option}={_plausible(action, allowed)}"
            elif not equals and action is not None and action.nargs != 0:
                pending = action
            filled.append(word)
            continue
        action = positionals[0] if positionals else None
        if action is not None and action.nargs not in ("*", "+"):
            positionals.pop(0)
        value = _plausible(action, allowed) if action is not None and _PLACEHOLDER.match(word) else word
        filled.append(value)
        if isinstance(action, argparse._SubParsersAction) and value in action.choices:
            parser = action.choices[value]
            positionals = [action for action in parser._actions if not action.option_strings]
    return filled, problems


def _names_a_command(words: list[str]) -> bool:
    """`smpc2rl tune` or `smpc2rl bench plan`: prose naming a command, not a command line."""
    parser: argparse.ArgumentParser = PARSER
    for word in words:
        choices = {
            name: sub
            for action in parser._actions
            if isinstance(action, argparse._SubParsersAction)
            for name, sub in action.choices.items()
        }
        if word not in choices:
            return False
        parser = choices[word]
    return True


def parse_problems(words: list[str]) -> list[str]:
    """Why `smpc2rl <words>` would not run as the docs mean it (empty: it parses cleanly)."""
    if words and _names_a_command(words):
        return []
    filled, problems = fill(words)
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            args = PARSER.parse_args(filled)
    except SystemExit as exit_:
        if exit_.code:
            problems.append(f"`smpc2rl {shlex.join(filled)}`: {stderr.getvalue().strip().splitlines()[-1]}")
        return problems
    # main() checks comma-separated name lists after parsing, where an empty one is allowed
    for field, allowed in getattr(args, "allowed", {}).items():
        bad = [value for value in getattr(args, field) if value not in allowed]
        if bad:
            problems.append(f"{field}: {bad} not in {', '.join(allowed)}")
    return problems


COMMANDS = [command for path in DOCS for command in doc_commands(path)]


def test_the_docs_show_commands_from_every_file_kind() -> None:
    """Guards the collector: if it found nothing, the test below would pass vacuously."""
    files = {command.where.split(":")[0] for command in COMMANDS}
    assert {"README.md", "docs/BENCHMARKS.md", "docs/GPU.md", "docs/CLI.md", "docs/ADDING_A_TASK.md"} <= files
    assert any(name.startswith("docs/reports/") for name in files)
    assert len(COMMANDS) > 100


@pytest.mark.parametrize("command", COMMANDS, ids=[command.where for command in COMMANDS])
def test_every_command_in_the_docs_parses_without_old_spellings(command: DocCommand) -> None:
    assert parse_problems(command.words) == [], command.text


def test_a_bad_command_is_caught_and_a_placeholder_is_not_one() -> None:
    """The checker itself: what it must refuse, and what it must fill rather than refuse."""
    assert parse_problems(["plan", "--task", "FILLED", "--samples-per-tile", "K", "--tiles", "M"]) == []
    assert parse_problems(["ablate", "FIGURE", "--preset", "P", "--seeds", "N", "--budget", "B"]) == []
    assert parse_problems(["bench", "sim", "--scenes", "...", "--worlds", "$WORLDS"]) == []
    assert parse_problems(["tune"]) == parse_problems(["deploy", "sim2sim"]) == []
    assert "--samples is the old spelling of --samples-per-tile" in parse_problems(["plan", "--samples", "32"])
    assert parse_problems(["plan", "--max-wall", "5"])[0].startswith("--max-wall: not a flag")
    assert "invalid choice" in parse_problems(["tune", "--preset", "P", "--budget", "paper"])[-1]
    assert "required" in parse_problems(["train", "--steps", "10"])[-1]
    assert parse_problems(["bench", "sim", "--scenes", "moon"])[0].startswith("scenes: ['moon'] not in spot")
