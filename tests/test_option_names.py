"""One name per meaning: every command's options against the table in docs/index.md.

The commands are read through the lazy registry of ``vlrc_eval.cli.main`` (every command a
user can run); the table is the one a user reads. Old names give a one-line usage error.
"""
from __future__ import annotations

import re
from pathlib import Path

import click
import pytest

from vlrc_eval.cli.main import cli, main

INDEX = Path(__file__).resolve().parents[1] / "docs" / "index.md"
GROUP = "vlrc-eval"


def _table(header: str) -> list[list[str]]:
    """The rows (cells stripped) of the markdown table whose header row is ``header``."""
    lines = INDEX.read_text().splitlines()
    start = lines.index(header)
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        rows.append(cells)
    return rows


def _names(cell: str) -> frozenset[str]:
    return frozenset(re.findall(r"`(-[^`]+)`", cell))


def _commands(cell: str) -> set[str]:
    return {c.strip() for c in cell.split(",") if c.strip()}


def option_table() -> list[tuple[frozenset[str], str, set[str]]]:
    rows = _table("| option | meaning | type / unit | commands |")
    return [(_names(r[0]), r[1], _commands(r[3])) for r in rows]


def renamed_table() -> list[tuple[str, str, set[str]]]:
    rows = _table("| old name | new name | commands |")
    return [(r[0].strip("`"), r[1].strip("`"), _commands(r[2])) for r in rows]


def commands(root: click.Group = cli) -> dict[str, click.Command]:
    """Every command by the name a user types (a group's subcommands as "group sub")."""
    found: dict[str, click.Command] = {}

    def walk(prefix: str, group: click.Group) -> None:
        ctx = click.Context(group)
        for name in group.list_commands(ctx):
            cmd = group.get_command(ctx, name)
            full = f"{prefix} {name}".strip()
            found[full] = cmd
            if isinstance(cmd, click.Group):
                walk(full, cmd)

    walk("", root)
    return {GROUP: root, **found}


def test_subcommands_are_read_too():
    """A command group's subcommands are commands of the table ("export clipseg")."""
    sub = click.Command("sub", params=[click.Option(["--x"])])
    root = click.Group("root", commands=[click.Group("grp", commands=[sub])])
    found = commands(root)
    assert set(found) == {GROUP, "grp", "grp sub"}
    assert [o.name for o in options(found["grp sub"])] == ["x"]


def options(cmd: click.Command, hidden: bool = False) -> list[click.Option]:
    return [p for p in cmd.params if isinstance(p, click.Option) and p.hidden == hidden]


def test_tables_parse():
    table, renamed = option_table(), renamed_table()
    assert len(table) > 80 and all(names and meaning and cmds for names, meaning, cmds in table)
    assert len(renamed) >= 6 and all(old.startswith("--") for old, _, _ in renamed)


def test_every_option_is_in_the_table_with_its_command():
    table = {names: cmds for names, _, cmds in option_table()}
    missing = []
    for name, cmd in commands().items():
        for opt in options(cmd):
            names = frozenset(opt.opts + opt.secondary_opts)
            if names not in table:
                missing.append(f"{name} {'/'.join(sorted(names))}: no row in docs/index.md")
            elif name not in table[names]:
                missing.append(f"{name} {'/'.join(sorted(names))}: the row lacks {name}")
    assert not missing, ("add the option to the table in docs/index.md (an existing name "
                         "when it means the same thing):\n" + "\n".join(missing))


def test_every_row_is_an_option_of_each_command_it_names():
    available = commands()
    wrong = []
    for names, _, cmds in option_table():
        for name in sorted(cmds):
            if name not in available:
                wrong.append(f"{'/'.join(sorted(names))}: no command {name!r}")
                continue
            have = {frozenset(o.opts + o.secondary_opts) for o in options(available[name])}
            if names not in have:
                wrong.append(f"{'/'.join(sorted(names))}: {name} has no such option")
    assert not wrong, "\n".join(wrong)


def test_no_name_has_two_meanings():
    seen: dict[str, str] = {}
    clashes = []
    meanings = [meaning for _, meaning, _ in option_table()]
    for names, meaning, _ in option_table():
        for name in names:
            if name in seen:
                clashes.append(f"{name}: {seen[name]!r} and {meaning!r}")
            seen[name] = meaning
    assert not clashes, "\n".join(clashes)
    assert len(set(meanings)) == len(meanings), "two names share one meaning"
    # renamed names are not names of options with another meaning in the same command
    available = commands()
    for old, new, cmds in renamed_table():
        for name in cmds:
            visible = {n for o in options(available[name]) for n in o.opts + o.secondary_opts}
            assert old not in visible and new in visible, (name, old, new)


def test_hidden_options_are_the_renamed_names():
    renamed = {(old, name) for old, _, cmds in renamed_table() for name in cmds}
    hidden = {(o.opts[0], name) for name, cmd in commands().items()
              for o in options(cmd, hidden=True)}
    assert hidden == renamed


@pytest.mark.parametrize("old,new,command",
                         [(old, new, c) for old, new, cmds in renamed_table()
                          for c in sorted(cmds)])
def test_old_name_is_a_one_line_usage_error(old, new, command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*command.split(), old, "1"])
    captured = capsys.readouterr()
    assert exc.value.code == 2
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"error: {old} is now {new} ("), lines[0]
    assert "Traceback" not in captured.err


def test_old_name_wins_over_a_missing_required_option(capsys):
    """query --sequence 00 (and nothing else): the rename is said first, not 'missing'."""
    with pytest.raises(SystemExit) as exc:
        main(["query", "--sequence", "00"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.startswith("error: --sequence is now --sequences (")


def test_query_takes_exactly_one_sequence(capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["query", "--kitti", str(tmp_path), "--sequences", "00,01", "--pred",
              str(tmp_path), "--model", str(tmp_path / "m.onnx")])
    assert exc.value.code == 2
    assert "expected one sequence such as 00, got '00,01'" in capsys.readouterr().err
