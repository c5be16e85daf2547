"""Every bad input a newcomer tried (issue 24, items 8 and 9): one line naming the input, the exit code, nothing started.

One table: the command line, the exit code and the exact first line on stderr. Each runs in-process
through ``spider.cli.main.main`` (argparse's refusals are a SystemExit with the same code); a case
that names a file or folder checks that it was not created or changed. Placeholders: {tmp} the
test's folder (with ``bin`` 256 binary bytes, ``map.pgm`` a map image, ``file`` a text file, ``dir``
an empty folder), {port} a TCP port this test listens on. No traffic leaves the machine: the
unbindable address fails locally (EADDRNOTAVAIL), ``.invalid`` is refused without a DNS query, and
the only datagrams go to 127.0.0.1.

The wrong map: a 12 s run in the office world localising on the room's map, or on the office's map with
the wrong resolution, says so (a warning line, ``map_mismatch`` in metrics.json, exit code 4); the
office's own map gives no such flag.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest

from spider.cli.main import main

KEY_HINT = "check the path, or make a key with `spider pair --out {tmp}/no/link.key` and copy it to the robot (docs/robot.md, pairing)"
CASES = [
    # item 8: each was a traceback
    ("station-port-taken", ["station", "--bind", "127.0.0.1:{port}"], 2,
     "spider station: error: argument --bind: '127.0.0.1:{port}': port {port} is in use on 127.0.0.1 (another station or server?); "
     "choose another port, or 0 for any free one", []),
    ("bind-not-an-ip", ["station", "--bind", "999.1.1.1:8081"], 2,
     "spider station: error: argument --bind: '999.1.1.1:8081': 999.1.1.1 is not an IPv4 address (four numbers 0-255)", []),
    ("bind-not-ours", ["station", "--bind", "10.255.255.1:8082"], 2,
     "spider station: error: argument --bind: '10.255.255.1:8082': 10.255.255.1 is not an address of this machine; "
     "give one of its own (127.0.0.1, 0.0.0.0 for all)", []),
    ("serve-bind-not-ours", ["serve", "--backend", "sim", "--bind", "10.255.255.1:7770"], 2,
     "spider serve: error: argument --bind: '10.255.255.1:7770': 10.255.255.1 is not an address of this machine; "
     "give one of its own (127.0.0.1, 0.0.0.0 for all)", []),
    ("binary-commands", ["run", "--commands", "{tmp}/bin", "--out", "{tmp}/out"], 2,
     "spider run: error: argument --commands: {tmp}/bin is not a text file (byte 0x80 at offset 128); "
     "expected a command file (text lines 't command')", ["out"]),
    ("pgm-as-map", ["run", "--map", "{tmp}/map.pgm", "--out", "{tmp}/out"], 2,
     "spider run: error: argument --map: {tmp}/map.pgm is not a text file (byte 0x80 at offset 11); "
     "expected a map YAML (image, resolution, origin), not the map's image", ["out"]),
    ("pgm-as-world", ["run", "--world", "{tmp}/map.pgm", "--out", "{tmp}/out"], 2,
     "spider run: error: argument --world: {tmp}/map.pgm is not a text file (byte 0x80 at offset 11); "
     "expected a world map YAML (image, resolution, origin), not the map's image", ["out"]),
    ("world-a-directory", ["station", "--world", "{tmp}/dir"], 2,
     "spider station: error: argument --world: {tmp}/dir is a directory, not a file", []),
    ("pgm-as-localize-map", ["localize", "{tmp}/file", "--map", "{tmp}/map.pgm", "--out", "{tmp}/out"], 2,
     "spider localize: error: argument --map: {tmp}/map.pgm is not a text file (byte 0x80 at offset 11); "
     "expected a map YAML (image, resolution, origin), not the map's image", ["out"]),
    ("slam-out-is-a-file", ["slam", "{tmp}/file", "--out", "{tmp}/file"], 2,
     "spider slam: error: argument --out: {tmp}/file exists and is not a directory", []),
    ("out-in-proc", ["slam", "{tmp}/file", "--out", "/proc/x"], 2,
     "spider slam: error: argument --out: cannot write into /proc/x: /proc does not take new files (No such file or directory)", []),
    ("run-out-in-proc", ["run", "--out", "/proc/x/run"], 2,
     "spider run: error: argument --out: cannot write into /proc/x/run: /proc does not take new files (No such file or directory)", []),
    ("udp-port-out-of-range", ["run", "--backend", "udp://127.0.0.1:99999"], 2,
     "spider run: error: argument --backend: 'udp://127.0.0.1:99999': port 99999 is out of range (1-65535)", []),
    ("udp-host-unknown", ["run", "--backend", "udp://no.such.host.invalid:7770"], 2,
     "spider run: error: argument --backend: 'udp://no.such.host.invalid:7770': host no.such.host.invalid does not resolve "
     "(.invalid is a reserved domain)", []),
    ("station-description-missing", ["station", "--description", "{tmp}/no.yaml", "--bind", "127.0.0.1:0", "--out", "{tmp}/out"], 2,
     "spider station: error: robot description not found: {tmp}/no.yaml", ["out"]),
    ("station-udp-port-zero", ["station", "--backend", "udp://127.0.0.1:0"], 2,
     "spider station: error: argument --backend: 'udp://127.0.0.1:0': port 0 is out of range (1-65535)", []),
    ("pair-out-a-directory", ["pair", "--out", "{tmp}/dir"], 2,
     "spider pair: error: argument --out: {tmp}/dir is a directory; give a file path (e.g. {tmp}/dir/link.key)", ["dir/link.key"]),
    ("binary-relations", ["slam", "{tmp}/file", "--out", "{tmp}/out", "--relations", "{tmp}/bin"], 2,
     "spider slam: error: argument --relations: {tmp}/bin is not a text file (byte 0x80 at offset 128); "
     "expected a Kuemmerle .relations file (text lines of relative poses)", ["out"]),
    ("sweep-reversed-range", ["sweep", "--speed-mps", "0.3", "0.1", "--out", "{tmp}/out"], 2,
     "spider sweep: error: --speed-mps MIN MAX: MIN 0.3 is above MAX 0.1", ["out"]),
    # item 9: each did the wrong thing without saying so
    ("sweep-negative-duration", ["sweep", "--duration-s", "-2", "--out", "{tmp}/out"], 2,
     "spider sweep: error: --duration-s must be > 0 s (walking time measured per trial), got -2", ["out"]),
    ("sweep-zero-cpus", ["sweep", "--num-cpus", "0", "--out", "{tmp}/out"], 2,
     "spider sweep: error: --num-cpus must be >= 1, got 0", ["out"]),
    ("eval-zero-cpus", ["eval", "--num-cpus", "0", "--out", "{tmp}/out"], 2,
     "spider eval: error: --num-cpus must be >= 1 (each scenario takes one CPU), got 0", ["out"]),
    ("eval-zero-goals", ["eval", "--goals", "0", "--out", "{tmp}/out"], 2,
     "spider eval: error: --goals must be >= 1 (random goals per goto scenario), got 0; "
     "to run only the exploration scenarios give --no-goto", ["out"]),
    ("eval-nothing-to-run", ["eval", "--no-goto", "--no-explore", "--out", "{tmp}/out"], 2,
     "spider eval: error: --no-goto and --no-explore together leave no scenario to run", ["out"]),
    ("station-negative-duration", ["station", "--duration", "-1", "--out", "{tmp}/out"], 2,
     "spider station: error: --duration must be > 0 s, got -1", ["out"]),
    ("mistyped-key", ["run", "--backend", "udp://127.0.0.1:9", "--key", "{tmp}/no/link.key", "--route", "room_loop",
                      "--duration", "1", "--quiet", "--out", "{tmp}/out"], 2,
     "spider run: error: link key file {tmp}/no/link.key does not exist; " + KEY_HINT, ["no/link.key", "no", "out"]),
    ("unknown-backend", ["run", "--backend", "foo"], 2,
     "spider run: error: argument --backend: unknown backend 'foo' (sim, real, udp://HOST:PORT)", []),
    ("teleop-unknown-backend", ["teleop", "--backend", "foo"], 2,
     "spider teleop: error: argument --backend: unknown backend 'foo' (sim, real, udp://HOST:PORT)", []),
    ("commands-a-directory", ["run", "--commands", "{tmp}/dir", "--out", "{tmp}/out"], 2,
     "spider run: error: argument --commands: {tmp}/dir is a directory, not a file", ["out"]),
    ("map-a-directory", ["run", "--map", "{tmp}/dir", "--out", "{tmp}/out"], 2,
     "spider run: error: argument --map: {tmp}/dir is a directory, not a file", ["out"]),
    ("slam-log-a-directory", ["slam", "{tmp}/dir", "--out", "{tmp}/out"], 2,
     "spider slam: error: argument log: {tmp}/dir is a directory, not a file", ["out"]),
    ("commands-missing", ["run", "--commands", "{tmp}/none.txt", "--out", "{tmp}/out"], 2,
     "spider run: error: argument --commands: {tmp}/none.txt not found", ["out"]),
]


@pytest.fixture
def inputs(tmp_path):
    """The test's folder with its input files, and a TCP port taken (listened on) for the test's length."""
    (tmp_path / "bin").write_bytes(bytes(range(256)))
    (tmp_path / "map.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes([128, 0, 205, 254] * 4))  # what write_map writes, small
    (tmp_path / "file").write_text("not a log\n")
    (tmp_path / "dir").mkdir()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        yield tmp_path, taken.getsockname()[1]


def _spider(argv: list[str], capsys) -> tuple[int, str]:
    """``spider ARGV`` in-process -> (exit code, stderr)."""
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's refusal
        rc = exc.code
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("argv, code, first_line, untouched", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_is_one_line_naming_it(argv, code, first_line, untouched, inputs, capsys, monkeypatch):
    tmp, port = inputs
    monkeypatch.chdir(tmp)  # a default ./runs/<stamp>/ would land here
    before = sorted(p.name for p in tmp.iterdir())
    fill = {"tmp": str(tmp), "port": str(port)}
    rc, err = _spider([a.format(**fill) for a in argv], capsys)
    assert rc == code, err
    assert err.splitlines() == [first_line.format(**fill)], err  # exactly one line, no traceback
    for rel in untouched:
        assert not (tmp / rel).exists(), f"{rel} was created"
    assert sorted(p.name for p in tmp.iterdir()) == before  # nothing written anywhere in the folder


def test_a_free_port_and_this_machine_s_address_pass_the_same_checks():
    """The checks refuse only what is wrong: a free port on loopback binds, port 0 is any free one."""
    from spider.link.address import check_bindable, parse_host_port, parse_udp_url

    assert parse_host_port(":0", default_host="127.0.0.1") == ("127.0.0.1", 0)
    assert parse_host_port("[::1]:8080") == ("::1", 8080)
    assert parse_udp_url("udp://localhost:7770") == ("localhost", 7770)
    check_bindable("127.0.0.1", 0)
    check_bindable("127.0.0.1", 0, socket.SOCK_DGRAM)


def _localise_in_the_office(map_yaml: Path, out: Path, capsys) -> tuple[int, str, dict]:
    rc, err = _spider(["run", "--world", "office", "--map", str(map_yaml), "--duration", "12", "--quiet", "--out", str(out)], capsys)
    return rc, err, json.loads((out / "metrics.json").read_text())["localization"]


def test_localising_on_the_room_s_map_in_the_office_says_the_map_does_not_match(tmp_path, capsys):
    from spider.paths import WORLDS_DIR

    room = WORLDS_DIR / "room.yaml"
    rc, err, loc = _localise_in_the_office(room, tmp_path / "wrong", capsys)
    assert rc == 4, err
    first = err.splitlines()[0]
    assert first.startswith(f"spider: warning: {room}: the map does not match: in the first 10."), err
    assert "no pose on the map explained the scans" in first and "is it the map of this place, at its resolution?" in first
    assert loc["map_mismatch"] is True and "no pose on the map explained the scans" in loc["map_mismatch_reason"]
    assert loc["ate_rmse_m"] > 1.0  # it really was lost: the flag is not a false alarm

    coarse = tmp_path / "coarse"  # the office's own map with the wrong resolution: the same image at 0.1 m/cell
    coarse.mkdir()
    (coarse / "office.pgm").write_bytes((WORLDS_DIR / "office.pgm").read_bytes())
    (coarse / "office.yaml").write_text((WORLDS_DIR / "office.yaml").read_text().replace("resolution: 0.05", "resolution: 0.1"))
    rc, err, loc = _localise_in_the_office(coarse / "office.yaml", tmp_path / "coarse-run", capsys)
    assert rc == 4 and err.startswith(f"spider: warning: {coarse / 'office.yaml'}: the map does not match"), err
    assert loc["map_mismatch"] is True

    rc, err, loc = _localise_in_the_office(WORLDS_DIR / "office.yaml", tmp_path / "right", capsys)
    assert rc == 0 and "warning" not in err, err
    assert loc["map_mismatch"] is False and loc["map_mismatch_reason"] is None
    assert loc["ate_rmse_m"] < 0.1
