"""What the CLI accepts as input, checked while the command line is parsed (argparse ``type=`` functions).

A bad value is one ``spider CMD: error: argument --FLAG: ...`` line and exit code 2 before anything
starts (spider/cli/main.py makes argparse's errors that one line): a file that is missing, a
directory, or binary where text is expected (a PGM given as the map YAML); an output folder that is
a file or cannot be created (``/proc/x``); an address (spider/link/address.py); a backend name.
The probe of an output folder creates and removes a temporary folder in its nearest existing
parent, nothing else; the real folder is made when the outputs are written.

``join_negative_values`` lets a value that starts with '-' follow its flag (``--goal -0.45,2.0``):
argparse takes any such token for an option unless it is a single negative number.
"""

from __future__ import annotations

import argparse
import re
import tempfile
from pathlib import Path
from typing import Callable

from spider.errors import ConfigError

BACKEND_CHOICES = "sim, real, udp://HOST:PORT"
_NUMBER_LIST = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?(,\s*-?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?)+$", re.IGNORECASE)


def _typed(check: Callable[[str], object], name: str) -> Callable[[str], object]:
    """An argparse type from a check that raises ConfigError (argparse shows ArgumentTypeError's message)."""
    def parse(text: str) -> object:
        try:
            return check(text)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name
    return parse


def input_file(text: str) -> Path:
    """An existing regular file; ConfigError naming it otherwise."""
    path = Path(text).expanduser()
    if path.is_dir():
        raise ConfigError(f"{text} is a directory, not a file")
    if not path.exists():
        raise ConfigError(f"{text} not found")
    if not path.is_file():
        raise ConfigError(f"{text} is not a regular file")
    return path


def text_file(text: str, what: str) -> Path:
    """An existing UTF-8 text file (``what`` says which kind, for the message)."""
    path = input_file(text)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {text} ({exc.strerror})") from None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{text} is not a text file (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                          f"expected {what}") from None
    return path


def output_dir(text: str) -> Path:
    """A folder that is there or can be made: not a file, and its nearest existing parent takes a new folder."""
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{text} exists and is not a directory")
    parent = path if path.is_dir() else path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"cannot create {text}: {parent} is not a directory")
    try:
        tempfile.TemporaryDirectory(prefix=".spider-probe-", dir=parent).cleanup()
    except OSError as exc:
        raise ConfigError(f"cannot write into {text}: {parent} does not take new files ({exc.strerror})") from None
    return path


def output_file(text: str) -> Path:
    """A file path to write: not a directory, in a folder that is there or can be made."""
    path = Path(text).expanduser()
    if path.is_dir():
        raise ConfigError(f"{text} is a directory; give a file path (e.g. {path / 'link.key'})")
    output_dir(str(path.parent))
    return path


def backend(text: str) -> str:
    """sim, real or udp://HOST:PORT (the address checked: spider/link/address.py)."""
    if text in ("sim", "real"):
        return text
    if text.startswith("udp://"):
        from spider.link.address import parse_udp_url

        parse_udp_url(text)
        return text
    raise ConfigError(f"unknown backend '{text}' ({BACKEND_CHOICES})")


WORLD_FILE_SUFFIXES = (".yaml", ".yml", ".pgm", ".png")


def world(text: str) -> str:
    """A built-in world's name (checked when the world loads) or a world map YAML, checked here as a text file."""
    if "/" in text or text.lower().endswith(WORLD_FILE_SUFFIXES):
        text_file(text, "a world map YAML (image, resolution, origin), not the map's image")
    return text


def host_port(default_host: str) -> Callable[[str], object]:
    """An argparse type for a listening HOST:PORT (``--bind``); ':PORT' means ``default_host``."""
    from spider.link.address import parse_host_port

    return _typed(lambda text: parse_host_port(text, default_host=default_host, listen=True), "HOST:PORT")


BACKEND = _typed(backend, "backend")
WORLD = _typed(world, "world")
INPUT_FILE = _typed(input_file, "file")
OUTPUT_DIR = _typed(output_dir, "directory")
OUTPUT_FILE = _typed(output_file, "file")


def text_input(what: str) -> Callable[[str], object]:
    """An argparse type for a text file of the kind ``what`` describes."""
    return _typed(lambda text: text_file(text, what), "file")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--flag -1,2`` -> ``--flag=-1,2`` for comma lists of numbers (X,Y or X,Y,YAW) that start with '-'."""
    out: list[str] = []
    for token in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _NUMBER_LIST.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out
