"""The robot link: msgpack over UDP between the station and ``spider serve`` on the robot.

protocol.py (framing, signing, validation), keys.py (the shared key file), scan_chunks.py (scans
in datagrams under 1200 bytes), watchdog.py (hold / power-down on silence), server.py (robot side),
station.py (``StationRobot``, the ``udp://HOST:PORT`` backend).
"""
