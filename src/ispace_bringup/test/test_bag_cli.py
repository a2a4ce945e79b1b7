"""The ``ispace record`` / ``ispace bag info`` commands in subprocesses on private domains.

Here, not in ``ispace_bag``: they run this package's ``ispace`` (the bag commands are its
``ispace.commands`` plugins, and ``ispace run --record``), and ``ispace_bag`` may not depend
on this package, which depends on it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from geometry_msgs.msg import Twist
from ispace_bag.bag import typestore
from ispace_bag.writer import BagWriter
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability
from std_msgs.msg import String

pytestmark = pytest.mark.host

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


# Publishes String '0', '1', ... on /count (reliable, keep all) once the recorder listens;
# prints 'acked N' when the first N are acknowledged by every subscriber, then goes on.
COUNTER = textwrap.dedent("""
    import sys
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('counter')
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(String, 'count', qos)
    first = int(sys.argv[1])
    while pub.get_subscription_count() == 0:
        rclpy.spin_once(node, timeout_sec=0.05)
    i = 0
    try:
        while True:
            pub.publish(String(data=str(i)))
            i += 1
            if i == first:
                ok = pub.wait_for_all_acked(Duration(seconds=10))
                print(f'acked {i}' if ok else 'not acked', flush=True)
            rclpy.spin_once(node, timeout_sec=0.01)
    except BaseException:
        pass
""")
FIRST = 50


def _wait_for(lines: list[str], text: str, deadline: float) -> bool:
    while not any(text in x for x in lines) and time.monotonic() < deadline:
        time.sleep(0.02)
    return any(text in x for x in lines)


def _counted(bag: Path) -> list[int]:
    """The /count messages of a bag as read by rosbags, checked against the mcap package."""
    from mcap.reader import make_reader

    with AnyReader([bag], default_typestore=typestore()) as reader:
        values = [int(reader.deserialize(raw, conn.msgtype).data)
                  for conn, _, raw in reader.messages() if conn.topic == '/count']
    with open(next(bag.glob('*.mcap')), 'rb') as fh:
        summary = make_reader(fh).get_summary()
        assert summary is not None  # finalised: the summary section was written
        fh.seek(0)
        raw = [m for _, ch, m in make_reader(fh).iter_messages() if ch.topic == '/count']
    assert len(raw) == len(values)
    assert summary.statistics is not None and summary.statistics.message_count == len(raw)
    return values


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_an_interrupted_record_keeps_every_message_written_before_the_signal(
        tmp_path: Path, sig: int) -> None:
    """The signal comes while messages flow: all acknowledged ones are in, without a gap."""
    env = _env(63 + (sig == signal.SIGTERM))
    out = tmp_path / 'bag'
    rec = subprocess.Popen([str(ISPACE), 'record', str(out), '--topics', '/count'], env=env,
                           text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    log: list[str] = []
    threading.Thread(target=_lines, args=(rec.stderr, log), daemon=True).start()
    talker = None
    try:
        deadline = time.monotonic() + 30.0
        assert _wait_for(log, 'recording into', deadline), ''.join(log)
        talker = subprocess.Popen([sys.executable, '-c', COUNTER, str(FIRST)], env=env,
                                  text=True, stdout=subprocess.PIPE)
        said: list[str] = []
        threading.Thread(target=_lines, args=(talker.stdout, said), daemon=True).start()
        assert _wait_for(said, 'acked', deadline), (said, ''.join(log))
        assert said[0].strip() == f'acked {FIRST}'
        rec.send_signal(sig)
        stdout, _ = rec.communicate(timeout=20)
    finally:
        for proc in (rec, talker):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(timeout=10)
    assert rec.returncode == 0, ''.join(log)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag']  # no partial folder left
    values = _counted(out)
    assert values == list(range(len(values))), values  # in order, none missing
    assert len(values) >= FIRST
    assert f'/count: {len(values)}' in stdout


# 32 KB Strings at 50 Hz (1.6 MB/s): the recorder's first 1 MiB chunk comes within a second.
BIG_TALKER = textwrap.dedent("""
    import rclpy
    from ispace_common.qos import COMMAND_QOS
    from std_msgs.msg import String
    rclpy.init()
    node = rclpy.create_node('big_talker')
    pub = node.create_publisher(String, 'big', COMMAND_QOS)
    node.create_timer(0.02, lambda: pub.publish(String(data='x' * 32_000)))
    try:
        rclpy.spin(node)
    except BaseException:
        pass
""")
# Runs a command with a file size limit (SIGXFSZ ignored: a write past it fails with EFBIG).
LIMITED = textwrap.dedent("""
    import os, resource, signal, sys
    limit = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    os.execv(sys.argv[2], sys.argv[2:])
""")


def _tmpfs_wrapper(mount: Path) -> list[str] | None:
    """A prefix running a command with a 512 KB tmpfs at ``mount``, or None if not allowed.

    The tmpfs lives in a private mount namespace (``unshare``): it goes with the process.
    """
    probe = ['unshare', '-rm', 'sh', '-c', f'mount -t tmpfs -o size=512k tmpfs {mount}']
    try:
        ok = subprocess.run(probe, capture_output=True, timeout=10).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return None
    if not ok:
        return None
    return ['unshare', '-rm', 'sh', '-c', f'mount -t tmpfs -o size=512k tmpfs {mount} && '
            'exec "$@"', 'sh']


@pytest.mark.parametrize('place', ['file_size_limit', 'small_tmpfs'])
def test_record_onto_a_full_disk_exits_2_and_leaves_nothing(tmp_path: Path,
                                                            place: str) -> None:
    env = _env(65 + (place == 'small_tmpfs'))
    where = tmp_path / 'disk'
    where.mkdir()
    out = where / 'bag'
    cmd = [str(ISPACE), 'record', str(out), '--topics', '/big', '--duration', '60']
    if place == 'file_size_limit':
        cmd = [sys.executable, '-c', LIMITED, str(256 * 1024), *cmd]
    else:
        prefix = _tmpfs_wrapper(where)
        if prefix is None:
            pytest.skip('cannot mount a tmpfs here (needs user namespaces or root): the '
                        'file size limit case covers a full disk')
        cmd = [*prefix, *cmd]
    talker = subprocess.Popen([sys.executable, '-c', BIG_TALKER], env=env,
                              stdout=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
        took = time.monotonic() - t0
    finally:
        talker.kill()
        talker.wait(timeout=10)
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert took < 50, took  # ended by the error, not by --duration
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f'error: cannot write bag {out}'), res.stderr[-2000:]
    why = 'File too large' if place == 'file_size_limit' else 'No space left on device'
    assert why in last and 'the partial bag is deleted' in last, last
    assert 'Traceback' not in res.stderr
    assert list(where.iterdir()) == []  # no bag, no partial folder


def _topic_counts(bag: Path) -> dict[str, int]:
    """Messages per topic, read in full by rosbags and by the mcap package (they agree)."""
    from mcap.reader import make_reader

    counts: dict[str, int] = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    by_mcap: dict[str, int] = {}
    with open(next(bag.glob('*.mcap')), 'rb') as fh:
        for _, channel, _ in make_reader(fh).iter_messages():
            by_mcap[channel.topic] = by_mcap.get(channel.topic, 0) + 1
    assert by_mcap == counts
    return counts


@pytest.mark.parametrize(('sig', 'mode'), [(signal.SIGINT, []), (signal.SIGTERM, []),
                                           (signal.SIGTERM, ['--processes'])],
                         ids=['SIGINT', 'SIGTERM', 'SIGTERM-processes'])
def test_an_interrupted_run_closes_its_bag_and_writes_its_results(tmp_path: Path, sig: int,
                                                                  mode: list[str]) -> None:
    """``ispace run --record`` stopped mid-run: the bag holds what the run counted.

    In one process (lockstep) the bag has exactly the frames and commands the run counted.
    Over DDS the recorder finds each topic on its own (graph scans), after the monitor, so
    it may miss the first messages: there the bag is only checked to be complete and
    readable. The results folder has an earlier result (``--overwrite``): its other files
    stay.
    """
    out, bag = tmp_path / 'results', tmp_path / 'bag'
    out.mkdir()
    (out / 'notes.txt').write_text('mine\n')
    (out / 'summary.json').write_text('{}\n')
    cmd = [str(ISPACE), 'run', '--record', str(bag), '--out', str(out), '--overwrite',
           '--time-limit', '600', '--json', *mode]
    run = subprocess.Popen(cmd, env=_env(67 + (sig == signal.SIGTERM) + len(mode)), text=True,
                           stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE)
    log: list[str] = []
    said: list[str] = []
    readers = [threading.Thread(target=_lines, args=(stream, into), daemon=True)
               for stream, into in ((run.stderr, log), (run.stdout, said))]
    for r in readers:
        r.start()
    try:
        # the recorder has the camera stream and the monitor its first frame: mid-run
        deadline = time.monotonic() + 60.0
        assert _wait_for(log, 'recording /camera/image_raw/compressed', deadline), ''.join(log)
        while not (out / 'overhead.png').exists() and time.monotonic() < deadline:
            assert run.poll() is None, ''.join(log)
            time.sleep(0.05)
        time.sleep(1.0)
        run.send_signal(sig)
        run.wait(timeout=60)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(timeout=10)
    for r in readers:
        r.join(timeout=10)
    assert run.returncode == 128 + sig, ''.join(log)[-2000:]
    summary = json.loads(said[-1])
    assert summary['reason'] == 'interrupted' and not summary['reached']
    assert json.loads((out / 'summary.json').read_text()) == summary
    assert (out / 'notes.txt').read_text() == 'mine\n'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bag', 'results']  # no partial
    counts = _topic_counts(bag)
    assert summary['frames'] > 0 and summary['commands'] > 0, summary
    if mode:
        assert counts.get('/camera/image_raw/compressed', 0) > 0, counts
    else:
        got = (counts['/camera/image_raw/compressed'], counts['/ugv0/cmd_vel'])
        assert got == (summary['frames'], summary['commands']), (counts, summary)
