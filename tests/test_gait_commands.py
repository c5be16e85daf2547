"""The command vocabulary: dataclasses shared by every source, the station's words, parse_word."""

from __future__ import annotations

import dataclasses

import pytest

from gait import commands as gait_commands
from spider.runtime import vocabulary as v
from spider.errors import ConfigError


def test_spider_vocabulary_re_exports_the_gait_dataclasses() -> None:
    assert v.Walk is gait_commands.Walk and v.LegFoot is gait_commands.LegFoot
    with pytest.raises(dataclasses.FrozenInstanceError):
        v.Walk(0.1).vx = 0.2  # type: ignore[misc]


def test_station_words_build_the_expected_commands() -> None:
    assert v.forward(0.2) == v.Walk(vx=0.2)
    assert v.backward(0.2) == v.Walk(vx=-0.2)
    assert v.rotate_left(0.5) == v.Walk(wz=0.5)
    assert v.rotate_right(0.5) == v.Walk(wz=-0.5)
    assert v.stop() == v.Stop() and v.power_on() == v.ServoPower(True) and v.power_off() == v.ServoPower(False)


def test_parse_word_reads_command_file_words_with_and_without_values() -> None:
    assert v.parse_word("forward") == v.Walk(vx=v.DEFAULT_SPEED_MPS)
    assert v.parse_word("BACKWARD", "0.05") == v.Walk(vx=-0.05)
    assert v.parse_word("rotate_right", 0.3) == v.Walk(wz=-0.3)
    assert v.parse_word(" stop ") == v.Stop()
    assert v.parse_word("power_off") == v.ServoPower(False)


def test_unknown_word_lists_the_valid_words() -> None:
    with pytest.raises(ConfigError, match="forward, backward, rotate_left, rotate_right, stop, power_on, power_off"):
        v.parse_word("jump")


@pytest.mark.parametrize("word, value", [("forward", "fast"), ("forward", float("nan")), ("stop", 1.0)])
def test_bad_values_are_config_errors(word: str, value: object) -> None:
    with pytest.raises(ConfigError):
        v.parse_word(word, value)
