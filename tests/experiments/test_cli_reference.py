"""docs/cli.md is the parser's own help: a changed option without the page rewritten fails."""

from __future__ import annotations

from pathlib import Path

from experiments import cli_reference

ROOT = Path(__file__).resolve().parents[2]


def test_docs_cli_page_is_up_to_date():
    page = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert page == cli_reference.page(), "run: python -m experiments.cli_reference"


def test_the_page_names_every_command():
    text = cli_reference.page()
    for name in cli_reference._subparsers(cli_reference.build_parser()):
        assert f"## wmm-rpa {name}\n" in text
