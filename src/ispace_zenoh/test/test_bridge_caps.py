"""A bridge process takes no oversized sample: 32 MiB puts are dropped as they arrive.

The bridge runs as ``ispace-bridge`` (its memory is its own); a rogue Zenoh peer on
loopback puts samples with valid metadata on one of its incoming keys, and a listener on
the bridge's ROS domain sees what it republishes. A 4 MiB image gets through (so the test
can fail), eight 32 MiB ones do not, and the bridge's peak resident memory grows by less
than 30 MB while they arrive.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from ispace_common.qos import SENSOR_QOS
from ispace_common.testing import RosHarness, spin_until
from ispace_zenoh.metadata import SampleMeta, encode
from ispace_zenoh.session import open_session, session_config
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

pytestmark = pytest.mark.host

BRIDGE = str(Path(sys.executable).parent / 'ispace-bridge')
WAIT = 30.0  # [s] for the bridge to start and a sample to cross (a busy machine)
BIG = 32 * 1024 * 1024  # [bytes]
GROWTH = 30 * 1024 * 1024  # [bytes] of peak resident memory at most
KEY = 'ispace/lab/ugv0/camera/image_raw'


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def _peak_rss(pid: int) -> int:
    """The process's peak resident set [bytes] (VmHWM)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) * 1024
    raise AssertionError('no VmHWM')


def _image(side: int) -> bytes:
    data = np.random.default_rng(3).integers(0, 256, side * side * 3, dtype=np.uint8)
    return bytes(serialize_message(Image(height=side, width=side, encoding='bgr8',
                                         step=3 * side, data=data.tobytes())))


def test_oversized_samples_are_dropped_and_memory_stays_bounded(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    domain = 60 + os.getpid() % 40
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    port = _free_port()
    bridge = subprocess.Popen(
        [BRIDGE, '--ros-args', '-r', '__ns:=/ugv0', '-p', 'site:=lab',
         '-p', 'incoming:=/camera/image_raw=sensor_msgs/msg/Image',
         '-p', f'listen:=tcp/127.0.0.1:{port}'],
        env=dict(os.environ), stdout=open(tmp_path / 'bridge.log', 'w'),
        stderr=subprocess.STDOUT)
    ros = RosHarness()
    rogue = None
    try:
        heard: list[int] = []
        ros.node('probe').create_subscription(Image, '/camera/image_raw',
                                              lambda m: heard.append(len(m)), SENSOR_QOS,
                                              raw=True)
        rogue = open_session(session_config('peer', [], [f'tcp/127.0.0.1:{port}']))
        pub = rogue.declare_publisher(KEY, encoding=zenoh.Encoding.APPLICATION_CDR,
                                      congestion_control=zenoh.CongestionControl.BLOCK)
        meta = encode(SampleMeta('sensor_msgs/msg/Image', False, False, 5))
        good = _image(1182)  # 4.0 MiB
        deadline = time.monotonic() + WAIT
        while not heard and time.monotonic() < deadline and bridge.poll() is None:
            pub.put(good, attachment=meta)
            spin_until(ros.executor, lambda: bool(heard), 0.5)
        assert heard, (tmp_path / 'bridge.log').read_text()
        assert heard[0] == len(good)
        Path(f'/proc/{bridge.pid}/clear_refs').write_text('5')  # the peak from now on
        before = _peak_rss(bridge.pid)
        heard.clear()
        big = b'\0' * BIG
        for _ in range(8):
            pub.put(big, attachment=meta)
        small = _image(64)
        deadline = time.monotonic() + WAIT
        while not heard and time.monotonic() < deadline:  # the link keeps order
            pub.put(small, attachment=meta)
            spin_until(ros.executor, lambda: bool(heard), 0.5)
        assert heard and set(heard) == {len(small)}, heard  # not one big one republished
        growth = _peak_rss(bridge.pid) - before
        assert growth < GROWTH, f'peak RSS grew {growth / 2**20:.1f} MiB'
        assert bridge.poll() is None
    finally:
        if rogue is not None:
            rogue.close()
        ros.close()
        bridge.send_signal(signal.SIGINT)
        try:
            bridge.wait(timeout=20)
        except subprocess.TimeoutExpired:
            bridge.kill()
            bridge.wait()
