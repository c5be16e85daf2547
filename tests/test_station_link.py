"""`spider station --backend udp://...` against `spider serve --backend sim` on loopback: the panel's Forward works over the link."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np

from spider.link.keys import load_key
from spider_eval.station_harness import browser, open_panel, running_station


def test_holding_forward_in_the_page_walks_the_served_twin_over_the_link(tmp_path):
    key_file = tmp_path / "link.key"
    load_key(key_file)
    env = dict(os.environ, MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1")
    serve = subprocess.Popen([sys.executable, "-m", "spider.cli.main", "serve", "--backend", "sim", "--bind", "127.0.0.1:0", "--world", "room",
                              "--key", str(key_file), "--duration", "120"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = serve.stdout.readline()
        assert "udp://127.0.0.1:" in line, line + serve.stderr.read()
        url = next(w for w in line.split() if w.startswith("udp://"))
        with running_station(tmp_path, backend=url, key=str(key_file)) as (station, session, probe, base):
            end = time.monotonic() + 30
            while not probe.pose and time.monotonic() < end:
                time.sleep(0.05)
            with browser() as b:
                page = open_panel(b, base, station.token)
                probe.wait_sim(3.0)  # stand up
                _, start, _ = probe.latest()
                box = page.locator("[data-drive=forward]").bounding_box()
                page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
                page.mouse.down()
                probe.wait_sim(5.0)
                _, stop, _ = probe.latest()
                page.mouse.up()
                assert "link" in page.locator("#status").inner_text()  # the link's counters are shown
                status = session.robot.status()
        walked = float(np.hypot(*(stop[:2] - start[:2])))
        assert walked >= 0.3, walked
        assert status["link_ok"] and sum(v for k, v in status["rx"].items() if k != "accepted") == 0
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.communicate(timeout=20)
