"""``--help`` of every command reads well in any terminal, and every usage error is one line.

"Wraps once" is checked precisely, for every command and group: at 80 columns no line is longer than 80, nothing
is cut off (no ``…``), and every line break inside a prose paragraph of the description is Rich's wrap at the
width (the next word would not have fitted); at 1,000 columns each prose paragraph and each option's help is one
line (the source's hand-wrapping never reaches the help). An example line of a docstring (an indented line) is
shown as it is, unwrapped, at 80 columns.
"""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.cli.helptext import paragraphs, tidy, type_word, usage_error_line

runner = CliRunner()


def _tree():
    """(argument path, click command) of the app and every command and group below it, tidied as ``main`` does."""
    from typer.main import get_command

    root = get_command(app)
    tidy(root)

    def walk(cmd, path):
        yield path, cmd
        for name, sub in sorted(getattr(cmd, "commands", {}).items()):
            yield from walk(sub, [*path, name])

    return list(walk(root, []))


TREE = _tree()
IDS = [" ".join(p) or "(top)" for p, _ in TREE]


def _help(path, columns):
    res = runner.invoke(app, [*path, "--help"], env={"COLUMNS": str(columns)})
    assert res.exit_code == 0, (path, res.output)
    return [line.rstrip() for line in res.stdout.splitlines()]


def _description(lines):
    """The lines of the description: after the usage line, before the first panel."""
    start = next(i for i, line in enumerate(lines) if line.strip().startswith("Usage:")) + 1
    end = next((i for i, line in enumerate(lines) if line.startswith("╭")), len(lines))
    return lines[start:end]


def _plain(text: str) -> str:
    return text.replace("\\[", "[")


def test_paragraphs_joins_prose_lines_and_keeps_example_lines():
    doc = """First line
    continues here.

    A second paragraph,
    wrapped by hand.

    Examples:
      sgim-repro run -a random
      sgim-repro figure 3   # a comment
    After an example: prose again
    joined.
    """
    assert paragraphs(doc) == (
        "First line continues here.\n\nA second paragraph, wrapped by hand.\n\nExamples:\n"
        "  sgim-repro run -a random\n  sgim-repro figure 3   # a comment\nAfter an example: prose again joined."
    )
    assert paragraphs(None) is None and paragraphs("one line") == "one line"
    assert paragraphs(paragraphs(doc)) == paragraphs(doc)  # idempotent: tidy may run more than once


@pytest.mark.parametrize(("path", "cmd"), TREE, ids=IDS)
def test_help_wraps_once_at_80_columns(path, cmd):
    lines = _help(path, 80)
    assert all(len(line) <= 80 for line in lines), [line for line in lines if len(line) > 80]
    assert not any("…" in line for line in lines), [line for line in lines if "…" in line]  # nothing cut off
    text = "\n".join(lines)
    assert not re.search(r"<(bool|str|int|path|list\[)", text), "a Typer-style <type> metavar is left"
    desc = _description(lines)
    width = 80 - 2  # the description is padded by one column each side
    for para in (paragraphs(cmd.help) or "").split("\n\n"):
        for src in para.split("\n"):
            if src[:1].isspace():  # an example line: shown as written, never wrapped
                assert " " + _plain(src) in desc, (path, src)
                continue
            words = _plain(src).split()
            # find the rendered lines of this prose line: they hold its words in order
            first = next(i for i, line in enumerate(desc) if line.split()[: len(words[:3])] == words[:3])
            got, i = [], first
            while len(got) < len(words):
                got += desc[i].split()
                i += 1
            assert got == words, (path, src)
            for a, b in zip(desc[first : i - 1], desc[first + 1 : i], strict=True):
                # a break is Rich's: the next word would not have fitted on the line before
                assert len(a.strip()) + 1 + len(b.split()[0]) > width, (path, a, b)


@pytest.mark.parametrize(("path", "cmd"), TREE, ids=IDS)
def test_every_paragraph_and_option_help_is_one_line_on_a_wide_terminal(path, cmd):
    lines = _help(path, 1000)
    desc = [line.strip() for line in _description(lines)]
    for para in (paragraphs(cmd.help) or "").split("\n\n"):
        for src in para.split("\n"):
            assert _plain(src.strip()) in desc, (path, src)
    for p in cmd.params:
        help_text = getattr(p, "help", None)
        if help_text:
            assert not help_text.rstrip().endswith(("...", "…")), (path, p.name)
            assert any(_plain(help_text) in line for line in lines), (path, p.name, help_text)


@pytest.mark.parametrize(("path", "cmd"), TREE, ids=IDS)
def test_one_usage_style_and_metavars_that_say_the_type(path, cmd):
    usage = next(line.strip() for line in _help(path, 200) if line.strip().startswith("Usage:"))
    arg = r"(\[?[A-Z][A-Z_]*(\.\.\.)?\]?)"
    assert re.fullmatch(rf"Usage: sgim-repro( [a-z-]+)* \[OPTIONS\]( COMMAND \[ARGS\]\.\.\.| {arg})*", usage), usage
    for p in cmd.params:
        word = type_word(p)
        if getattr(p, "is_flag", False):
            assert word == "", (path, p.name)
        else:
            assert re.fullmatch(r"TEXT|INTEGER|FLOAT|PATH|\[[\w.-]+(\|[\w.-]+)+\]", word), (path, p.name, word)


def test_metavar_words():
    cmds = {" ".join(p): c for p, c in TREE}
    run = {p.name: type_word(p) for p in cmds["run"].params}
    assert run["algorithm"] == "TEXT" and run["movements"] == "INTEGER" and run["out"] == "PATH"
    assert run["force"] == "" and run["viewer"] == "[none|save|spawn|serve]"
    usage = next(line for line in _help(["view"], 200) if "Usage:" in line)
    assert usage.strip() == "Usage: sgim-repro view [OPTIONS] RUN..."
    usage = next(line for line in _help(["figure"], 200) if "Usage:" in line)
    assert usage.strip() == "Usage: sgim-repro figure [OPTIONS] NUMBER"


# ----- every usage error: one line on stderr, exit 2 -------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["figur", "3"], "error: no command 'figur'; did you mean 'figure'?"),
        (["cache", "lst"], "error: no command 'lst' in `sgim-repro cache`; did you mean 'list'?"),
        (["frobnicate"], "error: no command 'frobnicate' (`sgim-repro --help` lists them)"),
        (
            ["figure", "3", "--protocl", "paper"],
            "error: no option '--protocl' for `sgim-repro figure`; did you mean '--protocol'?",
        ),
        (["run", "--zzz"], "error: no option '--zzz' for `sgim-repro run` (`sgim-repro run --help` lists them)"),
        (["figure", "3", "--protocol", "fast"], "error: --protocol: 'fast' is not one of quick, paper, tiny"),
        (
            ["figure", "3", "--protocol", "quik"],
            "error: --protocol: 'quik' is not one of quick, paper, tiny; did you mean 'quick'?",
        ),
        (["figure"], "error: missing argument 'NUMBER' (`sgim-repro figure --help`)"),
    ],
)
def test_a_usage_error_is_one_line(args, line):
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    assert res.stderr.splitlines() == [line] and res.stdout == ""


def test_a_bad_number_is_one_line_naming_the_option():
    for args in (["run", "--movements", "0"], ["run", "--movements", "x"], ["env", "show", "--samples", "-1"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 2 and len(res.stderr.splitlines()) == 1, res.output
        assert res.stderr.startswith(f"error: {args[-2]}: ") and "Value error" not in res.stderr, res.stderr


def test_an_unknown_set_field_names_the_closest_fields():
    res = runner.invoke(app, ["config", "show", "--set", "learner.windw=10"])
    assert res.exit_code == 2 and len(res.stderr.splitlines()) == 1, res.output
    assert "unknown field 'learner.windw'; did you mean 'learner.window'?" in res.stderr, res.stderr
    res = runner.invoke(app, ["config", "show", "--set", "windw=10"])  # a bare name: the closest bare names
    assert res.exit_code == 2 and "did you mean 'learner.window'?" in res.stderr, res.stderr
    res = runner.invoke(app, ["config", "show", "--set", "zzzzqqq=1"])  # nothing close: where the names are
    assert res.exit_code == 2 and len(res.stderr.splitlines()) == 1, res.output
    assert "no field is close" in res.stderr and "sgim-repro config show" in res.stderr
    assert len(res.stderr) < 200, res.stderr  # not the ~80 names


def test_usage_error_line_of_a_help_less_error():
    from typer._click.exceptions import UsageError

    assert usage_error_line(UsageError("Got unexpected extra argument (x).")) == (
        "got unexpected extra argument (x) (`sgim-repro --help`)"
    )
