"""Sockets of a DDS process (issue 16 item 10): every socket that receives is on 127.0.0.1, and
no datagram goes to an address that is not loopback. Fast DDS 2.14's UDPv4 transport (the one
rmw_fastrtps adds for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, next to the loopback profile's)
also opens send sockets on 0.0.0.0 and on each interface's address (ephemeral ports); no profile
setting removes them (docs/ros.md), so the test checks what matters: what binds a port to
receive, and where every datagram is sent (strace).

A socket's role is told two ways: by its port in /proc (the test's domain is one whose RTPS ports
lie below the ephemeral range, so a send socket can never sit on one of them), and by the bind()
call strace sees (a receiving socket binds a port of its own; a send socket binds port 0)."""

import os
import re
import shutil
import socket
import struct
import subprocess
import sys

import pytest

from hums_runtime import environment

pytestmark = pytest.mark.ros

PROBE = """
import os, sys, time
from hums_runtime import environment
environment.ensure_ros_env()
import rclpy
from std_msgs.msg import String
rclpy.init(domain_id=int(sys.argv[1]))
n = rclpy.create_node("socket_probe")
pub = n.create_publisher(String, "/hums/socket_probe", 10)
sub = n.create_subscription(String, "/hums/socket_probe", lambda m: None, 10)
for _ in range(20):
    pub.publish(String(data="x"))
    rclpy.spin_once(n, timeout_sec=0.05)
print("READY", os.getpid(), flush=True)
sys.stdin.readline()
n.destroy_node()
rclpy.shutdown()
"""


def udp_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every UDP socket the process holds (/proc/net/udp + its fds)."""
    table = {}
    with open("/proc/net/udp") as f:
        for line in f.read().splitlines()[1:]:
            fields = line.split()
            ip_hex, port_hex = fields[1].split(":")
            table[fields[9]] = (socket.inet_ntoa(struct.pack("<I", int(ip_hex, 16))),
                                int(port_hex, 16))
    out = []
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:[") and link[8:-1] in table:
            out.append(table[link[8:-1]])
    return sorted(out)


def ephemeral_low() -> int:
    with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
        return int(f.read().split()[0])


def test_dds_receives_on_loopback_only(domain_id_below_ephemeral):
    domain_id = domain_id_below_ephemeral
    dds_ports = range(7400 + 250 * domain_id, 7400 + 250 * (domain_id + 1))
    # else an ephemeral send socket could sit on the domain's ports and read as receiving
    assert dds_ports.stop <= ephemeral_low(), (domain_id, ephemeral_low())
    env = environment.localhost_env(domain_id)
    p = subprocess.Popen([sys.executable, "-c", PROBE, str(domain_id)], env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line.startswith("READY"), line
        socks = udp_sockets(p.pid)
    finally:
        p.communicate("\n", timeout=30)
    receiving = [(a, port) for a, port in socks if port in dds_ports]
    assert receiving and all(a == "127.0.0.1" for a, _ in receiving), socks
    others = [(a, port) for a, port in socks if a != "127.0.0.1"]
    # what is left on other addresses: the transport's send sockets, ephemeral ports only
    assert all(port >= ephemeral_low() for _, port in others), socks


BIND = re.compile(r'^(\d+)\s+bind\(\d+, \{sa_family=AF_INET6?, sin6?_port=htons\((\d+)\), '
                  r'(?:sin_addr=inet_addr\("([0-9.]+)"\)|.*?inet_pton\(AF_INET6, "([^"]+)")')


def binds(lines: list[str]) -> list[tuple[str, int, bool]]:
    """(address, port, succeeded) of each IP bind() in an `strace -f` trace; a call that strace
    splits (`<unfinished ...>`, later `<... bind resumed>`) takes its thread's resumed result."""
    out, pending = [], {}
    for ln in lines:
        m = BIND.match(ln)
        if m:
            pid, port, addr = m.group(1), int(m.group(2)), m.group(3) or m.group(4)
            if ln.rstrip().endswith("<unfinished ...>"):
                pending[pid] = (addr, port)
            else:
                out.append((addr, port, ln.rstrip().endswith("= 0")))
        elif "<... bind resumed>" in ln:
            pid = ln.split()[0]
            if pid in pending:
                addr, port = pending.pop(pid)
                out.append((addr, port, ln.rstrip().endswith("= 0")))
    return out


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
def test_no_datagram_leaves_loopback(domain_id, tmp_path):
    env = environment.localhost_env(domain_id)
    trace = tmp_path / "trace.txt"
    p = subprocess.Popen(["strace", "-f", "-qq", "-e",
                          "trace=sendto,sendmsg,sendmmsg,connect,bind",
                          "-o", str(trace), sys.executable, "-c", PROBE, str(domain_id)],
                         env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    assert line.startswith("READY"), line
    p.communicate("\n", timeout=60)
    lines = trace.read_text().splitlines()
    text = "\n".join(ln for ln in lines if "bind(" not in ln and "bind resumed" not in ln)
    receiving = {(a, port) for a, port, ok in binds(lines) if ok and port != 0}
    # every socket bound to a port of its own (to receive) is on loopback; the send sockets
    # bind port 0 (the kernel picks an ephemeral one) on 0.0.0.0 and on each interface, and
    # Fast DDS's probes of whether a port is free (0.0.0.0, that port) fail with EADDRINUSE
    assert receiving and {a for a, _ in receiving} == {"127.0.0.1"}, sorted(receiving)
    dests = re.findall(r'sin_addr=inet_addr\("([0-9.]+)"\)', text)
    assert dests, "no datagram traced"  # the probe did talk (discovery, data)
    assert set(dests) == {"127.0.0.1"}, sorted(set(dests))
    assert "sin6_addr" not in text
