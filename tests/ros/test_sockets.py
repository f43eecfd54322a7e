"""Sockets of a DDS process (issue 16 item 10): every socket that receives is on 127.0.0.1, and
no datagram goes to an address that is not loopback. Fast DDS 2.14's UDPv4 transport (the one
rmw_fastrtps adds for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, next to the loopback profile's)
also opens send sockets on 0.0.0.0 and on each interface's address (ephemeral ports); no profile
setting removes them (docs/ros.md), so the test checks what matters: what binds a port to
receive, and where every datagram is sent (strace)."""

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


def test_dds_receives_on_loopback_only(domain_id):
    env = environment.localhost_env(domain_id)
    p = subprocess.Popen([sys.executable, "-c", PROBE, str(domain_id)], env=env,
                         stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line.startswith("READY"), line
        socks = udp_sockets(p.pid)
    finally:
        p.communicate("\n", timeout=30)
    dds_ports = range(7400 + 250 * domain_id, 7400 + 250 * (domain_id + 1))
    receiving = [(a, port) for a, port in socks if port in dds_ports]
    assert receiving and all(a == "127.0.0.1" for a, _ in receiving), socks
    others = [(a, port) for a, port in socks if a != "127.0.0.1"]
    # what is left on other addresses: the transport's send sockets, ephemeral ports only
    assert all(port >= 32768 for _, port in others), socks


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
def test_no_datagram_leaves_loopback(domain_id, tmp_path):
    env = environment.localhost_env(domain_id)
    trace = tmp_path / "trace.txt"
    p = subprocess.Popen(["strace", "-f", "-qq", "-e", "trace=sendto,sendmsg,sendmmsg,connect",
                          "-o", str(trace), sys.executable, "-c", PROBE, str(domain_id)],
                         env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    assert line.startswith("READY"), line
    p.communicate("\n", timeout=60)
    text = trace.read_text()
    dests = re.findall(r'sin_addr=inet_addr\("([0-9.]+)"\)', text)
    assert dests, "no datagram traced"  # the probe did talk (discovery, data)
    assert set(dests) == {"127.0.0.1"}, sorted(set(dests))
    assert "sin6_addr" not in text
