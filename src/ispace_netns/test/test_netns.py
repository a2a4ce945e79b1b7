"""Two hosts on one machine: the namespaces are made and removed, and only the veth joins them.

TCP from one namespace's veth address to the other's works, loopback does not cross, and
DDS with ``LOCALHOST`` discovery does not cross either (only a Zenoh link will). Skipped,
with the reason, where network namespaces cannot be made.
"""

from __future__ import annotations

import ipaddress
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ispace_bringup.core import RunCore
from ispace_bringup.graph import place
from ispace_bringup.placement import Where, placement
from ispace_netns.hosts import HostPair, free_network, ros_env

from ispace_netns import hosts

pytestmark = pytest.mark.host

REASON = hosts.unavailable_reason()
needs_netns = pytest.mark.skipif(REASON is not None, reason=str(REASON))
PREFIX = 'ispacetest'

# Prints its port, answers one connection's line with 'pong ' + line, then exits.
SERVER = """
import socket, sys
s = socket.create_server((sys.argv[1], 0))
s.settimeout(10.0)
print(s.getsockname()[1], flush=True)
c, _ = s.accept()
c.settimeout(5.0)
c.sendall(b'pong ' + c.recv(64))
c.close()
"""
# Connects to host:port and prints the answer, or 'refused'.
CLIENT = """
import socket, sys
try:
    c = socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=5.0)
except OSError as exc:
    print('refused', type(exc).__name__)
else:
    c.sendall(b'ping')
    print(c.recv(64).decode())
"""
# Subscribes /clock; prints 'heard' at the first message; on stdin's end (or after 60 s)
# prints the messages heard and the nodes it discovered, as JSON.
LISTENER = """
import json, sys, threading, time
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node('listener_' + sys.argv[1], context=ctx)
heard = []
def on_clock(msg):
    if not heard:
        print('heard', flush=True)
    heard.append(msg)
node.create_subscription(Clock, '/clock', on_clock, 10)
done = threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
executor = SingleThreadedExecutor(context=ctx)
executor.add_node(node)
deadline = time.monotonic() + 60.0
while not done.is_set() and time.monotonic() < deadline:
    executor.spin_once(timeout_sec=0.05)
nodes = sorted(ns.rstrip('/') + '/' + n for n, ns in node.get_node_names_and_namespaces())
print(json.dumps({'messages': len(heard), 'nodes': nodes}), flush=True)
executor.shutdown()
node.destroy_node()
rclpy.shutdown(context=ctx)
"""


def _host_links() -> set[str]:
    out = subprocess.run(['ip', '-j', 'link'], capture_output=True, text=True, check=True)
    return {link['ifname'] for link in json.loads(out.stdout)}


def test_free_network_skips_what_is_taken() -> None:
    everything_low = [ipaddress.IPv4Network('10.0.0.0/9')]
    net = free_network(0, everything_low)
    assert net.prefixlen == 30 and net.subnet_of(hosts.POOL)
    assert net.subnet_of(ipaddress.IPv4Network('10.128.0.0/9'))
    assert free_network(7, []) != free_network(8, [])  # side by side pairs differ
    small = ipaddress.IPv4Network('10.1.2.0/28')
    taken = [ipaddress.IPv4Network(n) for n in ('10.1.2.0/30', '10.1.2.5/32', '10.1.2.12/30')]
    assert free_network(0, taken, pool=small) == ipaddress.IPv4Network('10.1.2.8/30')
    with pytest.raises(hosts.NetnsError):
        free_network(0, [small], pool=small)


def test_the_reason_namespaces_cannot_be_made(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(hosts.os, 'geteuid', lambda: 1000)
    assert 'root' in str(hosts.unavailable_reason())
    monkeypatch.setattr(hosts.os, 'geteuid', lambda: 0)
    monkeypatch.setattr(hosts.shutil, 'which', lambda name: None)
    assert 'no `ip` command' in str(hosts.unavailable_reason())
    monkeypatch.setattr(hosts.shutil, 'which', lambda name: '/usr/sbin/ip')
    calls: list[tuple[str, ...]] = []

    def refused(*args: str, check: bool = True) -> None:
        calls.append(args)
        raise hosts.NetnsError('ip netns add x: Operation not permitted')

    monkeypatch.setattr(hosts, '_ip', refused)
    assert str(hosts.unavailable_reason()).startswith('`ip netns add` failed: ')
    assert calls[0][:2] == ('netns', 'add') and len(calls) == 1


@needs_netns
def test_pair_is_made_and_removed_even_when_the_body_raises() -> None:
    links = _host_links()
    with pytest.raises(RuntimeError, match='body'), HostPair(PREFIX) as pair:
        assert pair.network is not None and pair.network.prefixlen == 30
        assert not any(pair.network.overlaps(t) for t in hosts._taken_networks())
        names = [pair.a.name, pair.b.name]
        assert set(names) <= set(hosts.namespaces())
        for host in (pair.a, pair.b):
            out = host.run(['ip', '-j', '-4', 'addr'])
            addrs = {i['local']: (link['ifname'], 'UP' in link['flags'])
                     for link in json.loads(out.stdout) for i in link['addr_info']}
            assert addrs == {'127.0.0.1': ('lo', True), host.address: ('veth0', True)}
        assert _host_links() == links  # the veth lives in the namespaces only
        left = pair.b.popen([sys.executable, '-c', 'import time; time.sleep(60)'])
        raise RuntimeError('body')
    assert left.returncode is not None  # stopped on the way out
    assert not set(names) & set(hosts.namespaces())
    assert _host_links() == links
    pair.close()  # idempotent


@needs_netns
def test_leftovers_of_a_dead_run_are_removed_and_live_ones_kept() -> None:
    dead = subprocess.Popen([sys.executable, '-c', 'pass'])
    dead.wait()
    zombie = subprocess.Popen([sys.executable, '-c', 'pass'])  # ended, not yet reaped
    os.waitid(os.P_PID, zombie.pid, os.WEXITED | os.WNOWAIT)
    stale = [f'{PREFIX}-{dead.pid}-0-site', f'{PREFIX}-{zombie.pid}-3-nc']
    live = f'{PREFIX}-{os.getppid()}-0-nc'
    for name in (*stale, live):
        subprocess.run(['ip', 'netns', 'add', name], check=True)
    subprocess.run(['ip', '-n', stale[0], 'link', 'add', 'name', 'veth0', 'type', 'veth',
                    'peer', 'name', 'veth1'], check=True)
    try:
        with HostPair(PREFIX) as pair:
            present = set(hosts.namespaces())
            assert not set(stale) & present and live in present
            assert {pair.a.name, pair.b.name} <= present
    finally:
        zombie.wait()
        for name in (*stale, live):
            subprocess.run(['ip', 'netns', 'del', name], check=False, capture_output=True)


@needs_netns
def test_tcp_crosses_the_veth_and_loopback_does_not() -> None:
    with HostPair(PREFIX) as pair:
        for bind, connect, answer in ((pair.a.address, pair.a.address, 'pong ping'),
                                      ('127.0.0.1', '127.0.0.1', 'refused')):
            server = pair.a.popen([sys.executable, '-c', SERVER, bind],
                                  stdout=subprocess.PIPE)
            assert server.stdout is not None
            port = server.stdout.readline().decode().strip()
            assert port.isdigit()
            client = pair.b.run([sys.executable, '-c', CLIENT, connect, port])
            assert client.stdout.startswith(answer), client
            if answer == 'refused':  # the server in a is still there, on its own loopback
                assert server.poll() is None
                local = pair.a.run([sys.executable, '-c', CLIENT, connect, port])
                assert local.stdout.startswith('pong ping'), local
            assert server.wait(timeout=10.0) == 0


def _listen(host: hosts.Host, tag: str, env: dict[str, str]) -> subprocess.Popen[bytes]:
    return host.popen([sys.executable, '-c', LISTENER, tag], env=env,
                      stdin=subprocess.PIPE, stdout=subprocess.PIPE)


def _summary(proc: subprocess.Popen[bytes]) -> dict[str, object]:
    out, _ = proc.communicate(timeout=15.0)  # closes its stdin: the listener ends
    return json.loads(out.decode().strip().splitlines()[-1])


@needs_netns
def test_dds_is_heard_in_its_own_namespace_and_not_across(tmp_path: Path) -> None:
    env = ros_env(150 + os.getpid() % 50, dict(os.environ, RCUTILS_LOGGING_BUFFERED_STREAM='0'))
    sim_exe = str(Path(sys.executable).parent / 'ispace-sim')
    with HostPair(PREFIX) as pair:
        far = _listen(pair.b, 'far', env)
        near = _listen(pair.a, 'near', env)
        with open(tmp_path / 'sim.log', 'w') as log:
            sim = pair.a.popen([sim_exe], env=env, stdout=log, stderr=subprocess.STDOUT)
        assert near.stdout is not None
        # bounded: readline returns at 'heard' or at the listener's own 60 s end
        assert near.stdout.readline() == b'heard\n', (tmp_path / 'sim.log').read_text()
        window = time.monotonic() + 2.0  # the far side gets as long again and more
        while time.monotonic() < window and far.poll() is None and sim.poll() is None:
            time.sleep(0.05)
        assert sim.poll() is None
        near_seen, far_seen = _summary(near), _summary(far)
    assert '/sim' in near_seen['nodes']
    assert far_seen == {'messages': 0, 'nodes': ['/listener_far']}


@needs_netns
def test_a_fleet_node_starts_inside_a_namespace_through_its_launcher(tmp_path: Path) -> None:
    env = ros_env(150 + os.getpid() % 50, dict(os.environ, RCUTILS_LOGGING_BUFFERED_STREAM='0'))
    sim = place('sim', robot='ugv0')
    with HostPair(PREFIX) as pair:
        def launcher(where: Where, cmd: list[str],
                     base: dict[str, str]) -> tuple[list[str], dict[str, str]]:
            assert where == Where('site', 'sim') and base['ROS_DOMAIN_ID'] == env['ROS_DOMAIN_ID']
            return pair.a.wrap(cmd, base)

        fleet = RunCore(placement((sim,), mode='processes'), {sim.fqn: {'world': 'default'}},
                        tmp=tmp_path, logs=tmp_path, env=env, log=lambda line: None,
                        launcher=launcher)
        near = _listen(pair.a, 'near', env)
        try:
            fleet.start_all()
            assert near.stdout is not None
            assert near.stdout.readline() == b'heard\n', (tmp_path / 'sim.log').read_text()
            pid = fleet.pids()[sim.fqn]  # by now past `ip netns exec`'s setns and exec
            where = subprocess.run(['ip', 'netns', 'identify', str(pid)], capture_output=True,
                                   text=True, timeout=10.0, check=True)
            assert where.stdout.split() == [pair.a.name]  # the node itself, in the namespace
            assert _summary(near)['messages'] > 0
        finally:
            fleet.stop()
        assert fleet.procs['sim'].returncode is not None
