"""Link key files: `spider pair` makes one load_key reads; a file of raw bytes is a clear error, not a traceback."""

import os
import stat

import pytest

from spider.cli.main import main
from spider.errors import ConfigError
from spider.link.keys import fingerprint, load_key


@pytest.fixture
def raw_key(tmp_path):
    path = tmp_path / "k"
    path.write_bytes(bytes(range(128, 160)))  # what `head -c 32 /dev/urandom > k` makes: not text
    os.chmod(path, 0o600)
    return path


def test_a_key_file_of_raw_bytes_says_what_it_must_hold_and_how_to_make_one(raw_key):
    with pytest.raises(ConfigError, match=r"hex text .*raw bytes .*spider pair --out .*k --force"):
        load_key(raw_key)


@pytest.mark.parametrize("argv", [["serve", "--backend", "sim", "--duration", "0"],
                                  ["run", "--backend", "udp://127.0.0.1:9", "--route", "room_loop", "--duration", "0.1", "--quiet"]])
def test_serve_and_run_over_udp_end_with_one_error_line_on_a_raw_key(argv, raw_key, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--key", str(raw_key)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"spider {argv[0]}: error: link key file {raw_key} must hold the key as hex text")
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_pair_writes_a_private_key_load_key_reads_and_prints_its_fingerprint(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("SPIDER_LINK_KEY", raising=False)
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "cfg"))
    assert main(["pair", "--robot", "pi@spider1.local"]) == 0
    path = tmp_path / "cfg" / "spider" / "link.key"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and stat.S_IMODE(path.parent.stat().st_mode) == 0o700
    key = load_key(path, create=False)
    assert len(key) == 32
    out = capsys.readouterr().out
    assert f"key {fingerprint(key)}" in out
    assert f"scp -p {path} pi@spider1.local:.config/spider/link.key" in out


def test_pair_refuses_to_overwrite_without_force(tmp_path, capsys):
    path = tmp_path / "robot1.key"
    assert main(["pair", "--out", str(path)]) == 0
    first = path.read_bytes()
    assert main(["pair", "--out", str(path)]) == 2
    assert "already exists; pass --force" in capsys.readouterr().err
    assert path.read_bytes() == first  # unchanged
    assert main(["pair", "--out", str(path), "--force"]) == 0
    assert path.read_bytes() != first and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert load_key(path, create=False).hex() == path.read_text().strip()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot1.key"]  # no temporary file left behind
