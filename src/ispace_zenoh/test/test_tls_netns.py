"""A packet capture on the veth between two hosts sees no frame of a TLS Zenoh link.

The site and the NC run as Zenoh peers in two network namespaces joined by a veth pair
(:class:`ispace_netns.hosts.HostPair`); a raw packet socket on the site's veth records
every Ethernet frame while a camera-frame sample crosses. Over TLS its marker, its key and
the certificates' names are nowhere in the capture; over plain TCP the marker is (so the
test can fail). Skipped, with the reason, where network namespaces cannot be made.
"""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ispace_zenoh.tls import TlsFiles

from ispace_netns import hosts
from ispace_zenoh import certs, tls

REASON = hosts.unavailable_reason()
pytestmark = [pytest.mark.host, pytest.mark.skipif(REASON is not None, reason=str(REASON))]
SITE, NC = 'site-alpha', 'nc-omega'
KEY = f'ispace/{SITE}/ugv0/camera/image_raw_secret'
MARKER = b'ISPACE-VETH-MARKER-'
COUNT = 5000  # the frame: MARKER x COUNT, ~95 KB (more than the handshake, by far)
PORT = 7447
DEADLINE = 20.0  # [s] for the sample to cross (the processes start Zenoh first)

# A raw packet socket on a device: every frame it sees goes to a file; on SIGINT it takes
# the frames still queued, then ends.
CAPTURE = """
import signal, socket, sys
stop = []
signal.signal(signal.SIGINT, lambda *a: stop.append(1))
s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(3))
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
s.bind((sys.argv[1], 0))
s.settimeout(0.1)
print('ready', flush=True)
with open(sys.argv[2], 'wb') as out:
    while not stop:
        try:
            out.write(s.recv(1 << 16))
        except (socket.timeout, InterruptedError):
            pass
    s.setblocking(False)
    try:
        while True:
            out.write(s.recv(1 << 16))
    except BlockingIOError:
        pass
"""
# A Zenoh peer: 'listen' subscribes, prints 'got' on the payload (marker x count) and ends;
# 'connect' puts it again and again (the subscription takes a moment to arrive) until
# SIGINT; both end after 30 s at the latest.
PEER = """
import json, sys, time, zenoh
role, endpoint, settings, key, marker, count = sys.argv[1:7]
c = zenoh.Config()
base = {'mode': 'peer', 'scouting/multicast/enabled': False, 'scouting/gossip/enabled': False,
        'listen/endpoints': [endpoint] if role == 'listen' else [],
        'connect/endpoints': [endpoint] if role == 'connect' else []}
for k, v in {**base, **json.loads(settings)}.items():
    c.insert_json5(k, json.dumps(v))
s = zenoh.open(c)
want = marker.encode() * int(count)
end = time.monotonic() + 30
if role == 'listen':
    sub = s.declare_subscriber(key, zenoh.handlers.FifoChannel(64))
    print('ready', flush=True)
    while time.monotonic() < end:
        sample = sub.try_recv()
        if sample is None:
            time.sleep(0.01)
        elif sample.payload.to_bytes() == want:
            print('got', flush=True)
            break
else:
    while time.monotonic() < end:
        s.put(key, want)
        time.sleep(0.05)
s.close()
"""


def _line(proc: subprocess.Popen[bytes], want: str, wait: float) -> bool:
    """Whether ``proc`` prints the line ``want`` within ``wait`` seconds."""
    assert proc.stdout is not None
    end = time.monotonic() + wait
    while (left := end - time.monotonic()) > 0:
        ready, _, _ = select.select([proc.stdout], [], [], left)
        if not ready:
            break
        line = proc.stdout.readline()
        if not line:  # it ended
            return False
        if line.decode().strip() == want:
            return True
    return False


def _capture(scheme: str, tmp_path: Path) -> bytes:
    """The frames on the site's veth while one frame crosses from the site to the NC."""
    with hosts.HostPair(prefix='ispacetls', roles=('site', 'nc')) as pair:
        site, nc = pair.host('site'), pair.host('nc')
        settings: dict[str, dict[str, object]] = {SITE: {}, NC: {}}
        if scheme == 'tls':  # the NC listens: its certificate must name its veth address
            certs.write_deployment(tmp_path / 'c', certs.make_set(SITE, NC, [nc.address]))
            settings = {n: tls.tls_settings(TlsFiles.in_dir(tmp_path / 'c' / n))
                        for n in (SITE, NC)}
        out = tmp_path / f'{scheme}.raw'
        pipe = {'stdout': subprocess.PIPE, 'stderr': subprocess.DEVNULL}
        capture = site.popen([sys.executable, '-c', CAPTURE, site.device, str(out)], **pipe)
        assert _line(capture, 'ready', DEADLINE), 'the capture did not start'
        endpoint = f'{scheme}/{nc.address}:{PORT}'
        listener = nc.popen([sys.executable, '-c', PEER, 'listen', endpoint,
                             json.dumps(settings[NC]), KEY, MARKER.decode(), str(COUNT)], **pipe)
        assert _line(listener, 'ready', DEADLINE), 'the NC peer did not start'
        site.popen([sys.executable, '-c', PEER, 'connect', endpoint,
                    json.dumps(settings[SITE]), KEY, MARKER.decode(), str(COUNT)], **pipe)
        assert _line(listener, 'got', DEADLINE), 'the frame did not cross the veth'
        pair.close()  # stops the capture (SIGINT) and the peers
        return out.read_bytes()


def test_a_capture_on_the_veth_sees_no_frame_of_a_tls_link(tmp_path: Path) -> None:
    captured = _capture('tls', tmp_path)
    assert len(captured) > COUNT * len(MARKER)  # the frame crossed, encrypted
    assert MARKER not in captured and b'image_raw_secret' not in captured
    assert SITE.encode() not in captured and NC.encode() not in captured


def test_a_capture_on_the_veth_reads_a_plain_tcp_link(tmp_path: Path) -> None:
    captured = _capture('tcp', tmp_path)
    assert MARKER in captured and b'image_raw_secret' in captured
