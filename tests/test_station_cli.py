"""`spider station` as a person starts it: prints the URL with the token, refuses without it, drives, writes the run outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import httpx
from websockets.sync.client import connect


def test_spider_station_prints_a_token_url_serves_the_panel_drives_and_writes_the_outputs(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "spider.cli.main", "station", "--bind", "127.0.0.2:0", "--duration", "12", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert "spider station: open http://127.0.0.2:" in line, line + proc.stderr.read()
        url = line.split()[-1]
        base, token = url.split("/?token=")
        assert len(token) >= 20
        assert httpx.get(base + "/").status_code == 403
        with httpx.Client(base_url=base, follow_redirects=True) as client:  # the token once, then the cookie
            assert client.get(f"/?token={token}").status_code == 200 and "spider station" in client.get("/").text
            assert client.get("/static/js/legs.js").status_code == 200
        with connect(base.replace("http", "ws") + f"/ws?token={token}") as ws:
            hello = json.loads(ws.recv())
            assert hello[0] == "hello" and hello[1]["sim"]
            while json.loads(ws.recv())[0] != "state":  # the loop is running
                pass
            t_end = time.monotonic() + 4.0
            ws.send(json.dumps(["walk", {"vx": 0.1, "vy": 0.0, "wz": 0.0}]))
            state = None
            while time.monotonic() < t_end:
                ws.send('["ping", {}]')
                kind, payload = json.loads(ws.recv())
                if kind == "state":
                    state = payload
                    start = start if "start" in locals() else payload["truth"]["pose"]
            assert state["command"].startswith("Walk") and state["source"] == "station"
            assert state["truth"]["pose"][0] - start[0] > 0.1
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "WARNING" in err and "127.0.0.2" in err  # not the default address: said so
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["ticks"] > 200 and (out / "trajectory.tum").is_file() and (out / "map.yaml").is_file()
