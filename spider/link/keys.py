"""The key a station and its robot share: a file of 32 random bytes (hex), owner-only permissions.

Pairing = the same key file on both ends (docs/robot.md; ``spider pair`` makes one). The station side
(``StationRobot``) only reads a key: a missing file is an error naming it, never a new key that
could not match the robot's. ``load_key`` on the robot (``spider serve``) creates a missing file on first use
at the given path or the default location (``$SPIDER_LINK_KEY``, else ``$XDG_CONFIG_HOME/spider/link.key``,
i.e. ``~/.config/spider/link.key``) with mode 0600 in a 0700 directory; a key file readable by others is refused, as ssh refuses keys.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import stat
from pathlib import Path

from spider.errors import ConfigError

KEY_BYTES = 32


def default_key_path() -> Path:
    """$SPIDER_LINK_KEY if set, else $XDG_CONFIG_HOME/spider/link.key (~/.config/spider/link.key)."""
    if os.environ.get("SPIDER_LINK_KEY"):
        return Path(os.environ["SPIDER_LINK_KEY"]).expanduser()
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "spider" / "link.key"


MAKE_ONE = "make one with: spider pair --out {path} --force, then copy it to the other end (docs/robot.md)"


def create_key(path: Path, *, overwrite: bool = False) -> bytes:
    """Write a new random key to ``path`` as hex text with mode 0600; an existing file is an error
    unless ``overwrite`` (then it is replaced atomically, so a reader never sees half a key)."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    key = secrets.token_bytes(KEY_BYTES)
    target = path.with_name(path.name + f".{os.getpid()}.tmp") if overwrite else path
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError as exc:
        raise ConfigError(f"link key file {path} already exists; pass --force to replace it (the other end then needs the new key)") from exc
    with os.fdopen(fd, "w") as f:
        f.write(key.hex() + "\n")
    if overwrite:
        os.replace(target, path)
    return key


def load_key(path: str | Path | None = None, *, create: bool = True) -> bytes:
    """The link key from ``path`` (default location if None), created on first use if ``create``."""
    p = Path(path).expanduser() if path is not None else default_key_path()
    if not p.exists():
        if not create:
            make = "spider pair" if path is None else f"spider pair --out {p}"
            raise ConfigError(f"link key file {p} does not exist; check the path, or make a key with `{make}` "
                              "and copy it to the robot (docs/robot.md, pairing)")
        return create_key(p)
    mode = stat.S_IMODE(p.stat().st_mode)
    if mode & 0o077:
        raise ConfigError(f"link key file {p} is accessible by others (mode {mode:o}); run: chmod 600 {p}")
    raw = p.read_bytes()
    how = MAKE_ONE.format(path=p)
    try:
        key = bytes.fromhex(raw.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError) as exc:  # e.g. made with head -c 32 /dev/urandom: raw bytes, not text
        raise ConfigError(
            f"link key file {p} must hold the key as hex text ({2 * KEY_BYTES} hex digits on one line), "
            f"not {'raw bytes' if not raw.isascii() else 'this text'} ({len(raw)} bytes); {how}"
        ) from exc
    if len(key) < 16:
        raise ConfigError(f"link key file {p} holds {len(key)} bytes; at least 16 are needed ({KEY_BYTES} when generated); {how}")
    return key


def fingerprint(key: bytes) -> str:
    """Short fingerprint both ends print, to check they are paired without showing the key."""
    return hashlib.sha256(b"spider-link" + key).hexdigest()[:12]
