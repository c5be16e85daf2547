"""Command files: parsing, holding, and errors that name the line before any robot starts."""

from __future__ import annotations

import pytest

from spider.cli.main import main
from spider.runtime.command_file import load_command_file, parse_commands
from spider.runtime.command_source import ScriptSource, builtin_routes, route_path
from spider.errors import ConfigError
from spider.runtime.vocabulary import ServoPower, Stop, Walk


def test_words_velocities_and_comments_parse_into_timed_commands():
    text = "# a route\n\n0 power_on\n1 forward 0.2   # go\n5.5 0.1 -0.05 0.3\n8 rotate_right\n9 stop\n"
    cmds = parse_commands(text)
    assert [c.t_s for c in cmds] == [0.0, 1.0, 5.5, 8.0, 9.0]
    assert [c.line for c in cmds] == [3, 4, 5, 6, 7]
    assert cmds[0].command == ServoPower(True)
    assert cmds[1].command == Walk(vx=0.2)
    assert cmds[2].command == Walk(vx=0.1, vy=-0.05, wz=0.3)
    assert cmds[3].command.wz < 0 and cmds[3].command.vx == 0
    assert cmds[4].command == Stop()


def test_each_command_is_held_until_the_next_line():
    source = ScriptSource(parse_commands("1 forward 0.1\n3 rotate_left 0.4\n6 stop\n"))
    assert source.command(0.5) == Stop()  # before the first line: stand
    assert source.command(1.0) == Walk(vx=0.1)
    assert source.command(2.99) == Walk(vx=0.1)
    assert source.command(3.0) == Walk(wz=0.4)
    assert source.command(100.0) == Stop()
    assert source.end_s == 6.0


@pytest.mark.parametrize(
    "line, why",
    [
        ("2 forwrd 0.1", "unknown command 'forwrd'"),
        ("2 0.1 0.0", "three finite numbers"),
        ("x forward", "not a number of seconds"),
        ("2 stop 1", "takes no value"),
        ("2 forward fast", "not a finite number"),
        ("2 0.1 nan 0", "three finite numbers"),
        ("0.5 stop", "must not decrease"),
    ],
)
def test_a_malformed_line_is_an_error_naming_file_and_line(tmp_path, line, why):
    path = tmp_path / "route.txt"
    path.write_text(f"# header\n1 power_on\n{line}\n4 stop\n")
    with pytest.raises(ConfigError) as err:
        load_command_file(path)
    assert f"{path}, line 3" in str(err.value)
    assert why in str(err.value)


def test_an_empty_command_file_is_an_error(tmp_path):
    path = tmp_path / "empty.txt"
    path.write_text("# nothing here\n\n")
    with pytest.raises(ConfigError, match="no commands"):
        load_command_file(path)


def test_spider_run_with_a_malformed_line_fails_before_starting(tmp_path, capsys):
    path = tmp_path / "bad.txt"
    path.write_text("0 power_on\n1 forward 0.1\n2 walk_north\n")
    out = tmp_path / "out"
    assert main(["run", "--commands", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "line 3" in err and "walk_north" in err
    assert not out.exists()  # nothing ran, nothing written


def test_an_unknown_world_names_the_built_in_worlds(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "--world", "ofice", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "unknown world 'ofice'" in err
    for name in ("office", "room", "loop"):
        assert name in err
    assert not out.exists()


def test_an_unknown_route_names_the_built_in_routes():
    with pytest.raises(ConfigError) as err:
        route_path("nowhere")
    assert "room_loop" in str(err.value) and "office_loop" in str(err.value)


def test_every_built_in_route_parses_and_starts_with_power_on():
    assert {"room_loop", "office_loop", "loop_corridor"} <= set(builtin_routes())
    for name in builtin_routes():
        cmds = load_command_file(route_path(name))
        assert cmds[0].command == ServoPower(True)
        assert cmds[-1].command == Stop()


def test_goto_and_explore_lines_parse_into_loop_commands():
    from spider.runtime.vocabulary import Explore, Goal

    cmds = parse_commands("0 power_on\n2 goto 1.5 -0.5\n9 goto 0 0 1.57  # home\n20 explore\n")
    assert [c.command for c in cmds[1:]] == [Goal(1.5, -0.5, None), Goal(0.0, 0.0, 1.57), Explore()]


@pytest.mark.parametrize("line, why", [("2 goto 1", "goto takes X Y"), ("2 goto 1 x", "goto takes X Y"),
                                       ("2 goto 1 2 3 4", "goto takes X Y"), ("2 explore 3", "explore takes no value")])
def test_a_malformed_goto_or_explore_names_the_line(line, why):
    with pytest.raises(ConfigError, match=f"line 1: {why}"):
        parse_commands(line + "\n")
