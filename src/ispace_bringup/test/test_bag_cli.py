"""The ``ispace record`` / ``ispace bag info`` commands in subprocesses on private domains."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

from geometry_msgs.msg import Twist
from ispace_bringup.bag import typestore
from ispace_bringup.bag_writer import BagWriter
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability
from std_msgs.msg import String

ISPACE = Path(sys.executable).parent / 'ispace'


def _env(domain: int) -> dict[str, str]:
    return {**os.environ, 'ROS_DOMAIN_ID': str(domain),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}


def _ispace(*args: str, domain: int, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(ISPACE), *args], env=_env(domain), capture_output=True,
                          text=True, timeout=timeout)


def test_bag_info_prints_topics_and_counts_and_refuses_bad_bags(tmp_path: Path) -> None:
    bag = BagWriter(tmp_path / 'bag')
    bag.add_topic('/cmd_vel', 'geometry_msgs/msg/Twist', offered=[COMMAND_QOS])
    bag.add_topic('/note', 'std_msgs/msg/String', offered=[LATCHED_QOS])
    for i in range(7):
        bag.write('/cmd_vel', 5_000_000_000 + i * 250_000_000, serialize_message(Twist()))
    bag.write('/note', 6_000_000_000, serialize_message(String(data='hi')))
    bag.close()
    res = _ispace('bag', 'info', str(tmp_path / 'bag'), domain=60)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert any('/cmd_vel' in x and 'geometry_msgs/msg/Twist' in x and 'Count: 7' in x
               for x in lines), res.stdout
    assert any('/note' in x and 'std_msgs/msg/String' in x and 'Count: 1' in x
               and 'transient local' in x for x in lines), res.stdout
    assert 'Messages:          8' in res.stdout
    assert 'Duration:          1.500000000s' in res.stdout
    assert '(5.000000000)' in res.stdout and '(6.500000000)' in res.stdout  # start, end

    mcap = next((tmp_path / 'bag').glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:-100])  # truncated
    res = _ispace('bag', 'info', str(tmp_path / 'bag'), domain=60)
    assert res.returncode == 2 and 'error:' in res.stderr and 'bag' in res.stderr
    assert res.stdout == ''
    res = _ispace('replay', str(tmp_path / 'bag'), domain=60)
    assert res.returncode == 2 and 'truncated' in res.stderr

    existing = tmp_path / 'exists'
    existing.mkdir()
    res = _ispace('record', str(existing), '--duration', '1', domain=60)
    assert res.returncode == 2 and 'exists already' in res.stderr
    assert list(existing.iterdir()) == []

    # --duration ends a recording (nothing to record on this domain: an empty bag)
    res = _ispace('record', str(tmp_path / 'empty'), '--topics', '/nothing', '--duration',
                  '0.5', domain=60)
    assert res.returncode == 0 and 'bag is empty' in res.stderr, res.stderr
    res = _ispace('bag', 'info', str(tmp_path / 'empty'), domain=60)
    assert res.returncode == 0 and 'Messages:          0' in res.stdout


PUBLISHER = textwrap.dedent("""
    import rclpy
    from geometry_msgs.msg import Twist
    from ispace_common.qos import COMMAND_QOS, LATCHED_QOS
    from nav_msgs.msg import OccupancyGrid
    rclpy.init()
    node = rclpy.create_node('talker')
    grid = OccupancyGrid()
    grid.info.width, grid.info.height = 2, 1
    grid.data = [0, 100]
    node.create_publisher(OccupancyGrid, 'edge_map', LATCHED_QOS).publish(grid)
    pub = node.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
    node.create_timer(0.05, lambda: pub.publish(Twist()))
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
""")


def _lines(stream, into: list[str]) -> None:
    for line in stream:
        into.append(line)


def test_record_a_publisher_process_until_sigint(tmp_path: Path) -> None:
    """Record first, then start the talker; SIGINT once both topics are subscribed.

    The talker's fresh announcements are found fastest; a second passes before the SIGINT.
    """
    env = _env(61)
    out = tmp_path / 'run'
    rec = subprocess.Popen([str(ISPACE), 'record', str(out), '--topics', 'cmd_vel',
                            '/edge_map', '--duration', '30'], env=env, text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    log: list[str] = []
    reader = threading.Thread(target=_lines, args=(rec.stderr, log), daemon=True)
    reader.start()
    talker = None
    try:
        deadline = time.monotonic() + 20.0
        while not any('recording into' in x for x in log) and time.monotonic() < deadline:
            time.sleep(0.05)
        talker = subprocess.Popen([sys.executable, '-c', PUBLISHER], env=env,
                                  stdout=subprocess.DEVNULL)
        while sum('recording /' in x for x in log) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert sum('recording /' in x for x in log) == 2, ''.join(log)
        time.sleep(1.0)
        assert not out.exists()  # still in the hidden partial folder
        rec.send_signal(signal.SIGINT)
        stdout, _ = rec.communicate(timeout=15)
    finally:
        for proc in (rec, talker):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    reader.join(timeout=5)
    assert rec.returncode == 0, ''.join(log)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']  # no partial folder
    with AnyReader([out], default_typestore=typestore()) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in bag.connections}
        types = {c.topic: c.msgtype for c in bag.connections}
        for conn, _, raw in bag.messages():
            bag.deserialize(raw, conn.msgtype)
    assert types == {'/cmd_vel': 'geometry_msgs/msg/Twist',
                     '/edge_map': 'nav_msgs/msg/OccupancyGrid'}
    assert counts['/edge_map'] == 1 and counts['/cmd_vel'] >= 10, counts  # 20 Hz for 1 s
    assert qos['/edge_map'].durability == QosDurability.TRANSIENT_LOCAL
    assert f'/cmd_vel: {counts["/cmd_vel"]}' in stdout
