"""`hums monitor --foxglove` seen by a real Foxglove WebSocket client (protocol level).

One monitor with the bridge on a free loopback port; the dependency-free client of
foxglove_ws.py connects, checks serverInfo and the advertise of every system topic (cdr /
ros2msg / non-empty schema), subscribes to every channel the shipped bag has messages on, and
the bag is replayed into the graph. Every messageData frame is decoded the way Foxglove does, from
the *advertised* schema text (mcap_ros2's ros2msg parser and CDR decoder, an implementation
independent of the rosbags typestore that generated the schema), and must equal the bag's
message (every field; the raw CDR bytes too, up to DDS's zero padding to a multiple of 4 bytes),
one frame per bag message, in order. The frames'
timestamps must be the bridge's receive times. The server must listen on 127.0.0.1 only.
A scripted loopback server checks the client's own framing (fragments, ping, 16/64-bit lengths,
close) so a pass above is not a client that only understands the happy path.
"""

from __future__ import annotations

import base64
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from hums_mmae.tools import bagio
from hums_runtime import environment, system_topics

sys.path.insert(0, str(Path(__file__).resolve().parent))
import foxglove_ws as fws  # noqa: E402

pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]  # the repository: the tests live in it, installed or not
BAG = REPO / "bags" / "sample_flight"
RATE = 4.0  # the 10 s sample flight in 2.5 s: ~1600 msg/s through the bridge
MUST_FORWARD = (system_topics.PROB_TOPIC, f"{system_topics.SENSOR_PREFIX}/tip")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def non_loopback_ipv4() -> str | None:
    """An IPv4 address of this machine that is not 127/8 (SIOCGIFADDR per interface), or None."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _, name in socket.if_nameindex():
            try:
                res = fcntl.ioctl(s.fileno(), 0x8915, struct.pack("256s", name.encode()[:15]))
            except OSError:
                continue
            addr = socket.inet_ntoa(res[20:24])
            if not addr.startswith("127."):
                return addr
    return None


def tcp_listeners(port: int) -> list:
    """Local addresses (hex, as in /proc/net/tcp{,6}) of the sockets listening on ``port``."""
    out = []
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(f).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if state == "0A" and int(p, 16) == port:
                out.append((f.rsplit("/", 1)[-1], addr))
    return out


def plain(v):
    """A decoded message (rosbags dataclass or mcap_ros2 object) as nested plain values."""
    if v is None or isinstance(v, (bool, int, str, bytes)):
        return v
    if isinstance(v, (float, np.floating)):
        return "nan" if math.isnan(v) else float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return [plain(x) for x in v]
    if dataclasses.is_dataclass(v):  # rosbags: its constants are (ClassVar) fields, not data
        return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)
                if not f.name.startswith("__") and "ClassVar" not in str(f.type)}
    slots = [s for c in type(v).__mro__ for s in getattr(c, "__slots__", ())]
    if slots:
        return {s: plain(getattr(v, s)) for s in slots if not s.startswith("_")}
    return {k: plain(x) for k, x in vars(v).items() if not k.startswith("_")}


def schema_decoder(ch: dict):
    """What Foxglove does with an advertised channel: ros2msg schema text -> CDR decoder."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    assert ch["encoding"] == "cdr"
    dec = DecoderFactory().decoder_for(ch["encoding"], Schema(
        id=ch["id"], name=ch["schemaName"], encoding=ch["schemaEncoding"], data=ch["schema"].encode()))
    assert dec is not None, ch
    return dec


def connect(port: int, proc, timeout: float) -> fws.FoxgloveClient:
    """Connect as soon as the monitor's server is up (it starts after rclpy is initialised)."""
    end = time.monotonic() + timeout
    while True:
        try:
            return fws.FoxgloveClient(port)
        except (ConnectionRefusedError, fws.ConnectionClosed, ConnectionResetError):
            if proc.poll() is not None or time.monotonic() > end:
                raise
            time.sleep(0.1)


@pytest.fixture(scope="module")
def session(tmp_path_factory, domain_picker):
    tmp = tmp_path_factory.mktemp("foxglove")
    dom = domain_picker("foxglove-bridge")
    env = environment.localhost_env(dom)
    port = free_port()
    bag = {}  # topic -> [BagMessage] of the topics that have messages
    for m in bagio.read_bag(BAG):
        bag.setdefault(m.topic, []).append(m)
    assert all(bag.get(t) for t in MUST_FORWARD), sorted(bag)
    mon_err = open(tmp / "monitor.stderr", "w+")
    mon = subprocess.Popen([sys.executable, "-m", "hums_mmae.tools.monitor", "--foxglove", "--port", str(port),
                            "--duration", "60", "--json"], env=env, stdout=subprocess.PIPE,
                           stderr=mon_err, text=True)
    s = {"port": port, "bag": bag, "tmp": tmp}
    client = None
    try:
        t_conn = time.monotonic()
        try:
            client = connect(port, mon, timeout=30)
        except OSError as e:
            mon_err.seek(0)
            raise AssertionError(f"no Foxglove server on port {port}: {e!r}\n{mon_err.read()[-3000:]}") from e
        s["connect_s"] = time.monotonic() - t_conn
        s["subprotocol"] = client.ws.subprotocol
        s["server_info"] = client.wait_server_info()
        s["channels"] = client.wait_topics(system_topics.SYSTEM_TOPIC_TYPES, timeout=10)
        s["listeners"] = tcp_listeners(port)
        ext = non_loopback_ipv4()
        s["external"] = ext
        if ext is not None:
            try:
                socket.create_connection((ext, port), timeout=2).close()
                s["external_result"] = "connected"
            except OSError as e:
                s["external_result"] = e
        subs = {i + 1: s["channels"][t]["id"] for i, t in enumerate(sorted(bag))}
        s["subs"] = {sid: t for sid, t in zip(subs, sorted(bag))}
        client.subscribe(subs)
        # The protocol has no subscribe acknowledgement; the server handles one client's messages
        # in order, so a status answer to a message sent *after* the subscribe (the same
        # subscription again, which it refuses as a duplicate) means the subscriptions are in
        # place. Only then is the bag replayed: no message can race the subscription, so every
        # bag message must arrive, exactly once.
        n_status = len(client.status)
        client.subscribe({min(subs): subs[min(subs)]})
        client.wait_for(lambda: len(client.status) > n_status, 10, "status answer to the duplicate subscribe")
        s["ack_status"] = client.status[n_status:]
        s["t_replay0_ns"] = time.time_ns()
        t0 = time.monotonic()
        rp = subprocess.run([sys.executable, "-m", "hums_mmae.tools.replay", str(BAG), "--rate", str(RATE),
                             "--json"], env=env, capture_output=True, text=True, timeout=60)
        s["replay_s"] = time.monotonic() - t0
        assert rp.returncode == 0, rp.stderr[-3000:]
        s["replay"] = json.loads(rp.stdout)
        want = {sid: len(bag[t]) for sid, t in s["subs"].items()}
        try:  # the tail: replay returns once its messages are acked by the monitor's DDS reader
            client.wait_for(lambda: all(len(client.messages.get(sid, ())) >= n for sid, n in want.items()),
                            15, "every replayed message over the WebSocket")
        except TimeoutError as e:
            s["timeout"] = str(e)
        time.sleep(0.3)  # anything extra (duplicates) would show up now
        s["t_done_ns"] = time.time_ns()
        with client._cond:
            s["frames"] = {sid: list(client.messages.get(sid, ())) for sid in subs}
            s["status"] = list(client.status)
            s["client_error"] = client.error
        mon.send_signal(signal.SIGINT)
        out, _ = mon.communicate(timeout=30)
        s["monitor_rc"] = mon.returncode
        s["monitor"] = json.loads(out) if mon.returncode == 0 else None
        mon_err.seek(0)
        s["monitor_stderr"] = mon_err.read()
        yield s
    finally:
        if client is not None:
            client.close()
        if mon.poll() is None:
            mon.kill()
            mon.wait(5)
        mon_err.close()


def test_server_info_and_every_topic_advertised_with_its_ros2msg_schema(session):
    assert session["subprotocol"] in fws.SUBPROTOCOLS
    info = session["server_info"]
    assert info["op"] == "serverInfo" and info["name"] == "hums"
    assert isinstance(info.get("capabilities"), list) and info.get("sessionId")
    store = bagio.typestore()
    chans = session["channels"]
    assert len({ch["id"] for ch in chans.values()}) == len(chans)
    for topic, typ in system_topics.SYSTEM_TOPIC_TYPES.items():
        ch = chans[topic]
        assert ch["encoding"] == "cdr", ch
        assert ch["schemaEncoding"] == "ros2msg", ch
        assert ch["schemaName"] == typ, ch
        assert ch["schema"].strip(), ch
        assert ch["schema"] == store.generate_msgdef(typ, ros_version=2)[0]
        schema_decoder(ch)  # every schema parses (incl. the ones the bag has no messages for)


def test_every_bag_message_arrives_once_in_order_and_decodes_from_the_advertised_schema(session):
    s = session
    assert s["client_error"] is None, s["client_error"]
    assert s["monitor_rc"] == 0, s["monitor_stderr"][-3000:]
    assert not [st for st in s["status"] if st.get("level", 0) >= 2], s["status"]
    assert "timeout" not in s, (s["timeout"], {t: len(s["frames"][sid]) for sid, t in s["subs"].items()},
                                s["monitor"] and s["monitor"]["totals"])
    decoded_topics = set()
    for sid, topic in s["subs"].items():
        frames, expected = s["frames"][sid], s["bag"][topic]
        # the monitor got them all over DDS (else a loss would be the bridge's)
        assert s["monitor"]["totals"].get(topic) == len(expected), (topic, s["monitor"]["totals"])
        assert len(frames) == len(expected), (topic, len(frames), len(expected))
        assert all(f.subscription_id == sid for f in frames)
        dec = schema_decoder(s["channels"][topic])
        for i, (f, m) in enumerate(zip(frames, expected)):
            # the bytes the monitor got from DDS, unaltered; Fast DDS pads a serialized payload
            # to a multiple of 4 with zeros (the bag's /diagnostics are not), CDR readers ignore it
            pad = f.payload[len(m.raw):]
            assert f.payload[:len(m.raw)] == m.raw and len(pad) < 4 and not pad.strip(b"\0"), (topic, i)
            assert plain(dec(f.payload)) == plain(bagio.deserialize(m.raw, m.type_name)), (topic, i)
        decoded_topics.add(topic)
    assert set(MUST_FORWARD) <= decoded_topics
    # the two streams the dashboard is about, explicitly: (run, sample, probabilities) / (stamp, positions)
    prob_sid = next(sid for sid, t in s["subs"].items() if t == system_topics.PROB_TOPIC)
    dec = schema_decoder(s["channels"][system_topics.PROB_TOPIC])
    got = [(p.run, p.sample, list(p.probabilities)) for p in map(dec, (f.payload for f in s["frames"][prob_sid]))]
    ref = [(p.run, p.sample, list(p.probabilities))
           for p in (bagio.deserialize(m.raw, m.type_name) for m in s["bag"][system_topics.PROB_TOPIC])]
    assert got == ref
    tip = f"{system_topics.SENSOR_PREFIX}/tip"
    tip_sid = next(sid for sid, t in s["subs"].items() if t == tip)
    dec = schema_decoder(s["channels"][tip])
    got = [((j.header.stamp.sec, j.header.stamp.nanosec), list(j.position))
           for j in map(dec, (f.payload for f in s["frames"][tip_sid]))]
    ref = [((j.header.stamp.sec, j.header.stamp.nanosec), list(j.position))
           for j in (bagio.deserialize(m.raw, m.type_name) for m in s["bag"][tip])]
    assert got == ref


def test_message_timestamps_are_the_bridge_receive_times(session):
    s = session
    for sid, topic in s["subs"].items():
        frames = s["frames"][sid]
        if not frames:
            continue
        t = [f.log_time_ns for f in frames]
        assert all(a <= b for a, b in zip(t, t[1:])), topic  # one topic is logged in order
        # stamped by the monitor when it got the message: inside the replay window, before the
        # client read the frame (same machine, same wall clock)
        assert s["t_replay0_ns"] <= t[0] and t[-1] <= s["t_done_ns"], topic
        assert all(f.log_time_ns <= f.received_ns for f in frames), topic
    tip = f"{system_topics.SENSOR_PREFIX}/tip"
    sid = next(sid for sid, t in s["subs"].items() if t == tip)
    t = [f.log_time_ns for f in s["frames"][sid]]
    bag_span_s = (s["bag"][tip][-1].log_time_ns - s["bag"][tip][0].log_time_ns) / 1e9
    # replayed with its original timing / RATE: the receive times spread over about that long
    # (not the bag's log times, not one burst)
    assert (t[-1] - t[0]) / 1e9 >= 0.7 * bag_span_s / RATE, ((t[-1] - t[0]) / 1e9, bag_span_s)


def test_server_listens_on_loopback_only(session):
    listeners = session["listeners"]
    assert listeners == [("tcp", "0100007F")], listeners  # 127.0.0.1, and no IPv6 socket
    if session["external"] is None:
        pytest.skip("no non-loopback IPv4 address on this machine")
    assert isinstance(session["external_result"], ConnectionRefusedError), (
        session["external"], session["external_result"])
    with pytest.raises(ValueError):
        fws.FoxgloveClient(session["port"], host=session["external"])  # the client refuses, too


# ---------------------------------------------------------------------- the client's own framing
def _server_frame(opcode, payload=b"", fin=True) -> bytes:
    n = len(payload)
    head = bytes([(0x80 if fin else 0) | opcode])
    if n < 126:
        head += bytes([n])
    elif n < 1 << 16:
        head += bytes([126]) + struct.pack("!H", n)
    else:
        head += bytes([127]) + struct.pack("!Q", n)
    return head + payload


def _read_client_frame(conn, buf: bytearray) -> tuple:
    def need(n):
        while len(buf) < n:
            chunk = conn.recv(65536)
            if not chunk:
                raise EOFError
            buf.extend(chunk)
        out = bytes(buf[:n])
        del buf[:n]
        return out
    b0, b1 = need(2)
    n = b1 & 0x7F
    if n == 126:
        (n,) = struct.unpack("!H", need(2))
    elif n == 127:
        (n,) = struct.unpack("!Q", need(8))
    assert b1 & 0x80, "client frame not masked"
    key = need(4)
    data = need(n)
    return b0 & 0x0F, bytes(c ^ key[i % 4] for i, c in enumerate(data))


def test_client_framing_against_a_scripted_server():
    """Fragmented text with a ping inside, 16- and 64-bit lengths, pong, masked client frames,
    the subscribe message's exact JSON, and the close handshake."""
    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(1)
    seen = {}
    info = json.dumps({"op": "serverInfo", "name": "scripted", "capabilities": [], "sessionId": "1"}).encode()
    adv = json.dumps({"op": "advertise", "channels": [
        {"id": 5, "topic": "/x", "encoding": "cdr", "schemaName": "std_msgs/msg/String",
         "schema": "string data", "schemaEncoding": "ros2msg"}]}).encode()
    small, big = os.urandom(300), os.urandom(70000)

    def serve():
        conn, _ = lsock.accept()
        with conn:
            req = b""
            while b"\r\n\r\n" not in req:
                req += conn.recv(4096)
            head, _, rest = req.partition(b"\r\n\r\n")
            hdrs = {k.strip().lower(): v.strip() for k, _, v in
                    (h.partition(":") for h in head.decode().split("\r\n")[1:])}
            seen["protocols"] = hdrs.get("sec-websocket-protocol")
            accept = base64.b64encode(hashlib.sha1(hdrs["sec-websocket-key"].encode() + fws.WS_GUID).digest())
            conn.sendall(b"HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                         b"Sec-WebSocket-Accept: " + accept + b"\r\n"
                         b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
                         # the first frames in the same segment as the response
                         + _server_frame(fws.OP_TEXT, info[:10], fin=False)
                         + _server_frame(fws.OP_PING, b"hb")
                         + _server_frame(fws.OP_CONT, info[10:20], fin=False)
                         + _server_frame(fws.OP_CONT, info[20:], fin=True)
                         + _server_frame(fws.OP_TEXT, adv))
            buf = bytearray(rest)
            seen["pong"] = _read_client_frame(conn, buf)
            seen["subscribe"] = _read_client_frame(conn, buf)
            conn.sendall(_server_frame(fws.OP_BINARY, b"\x01" + struct.pack("<IQ", 3, 12345) + small)
                         + _server_frame(fws.OP_BINARY, b"\x01" + struct.pack("<IQ", 3, 2**63 + 7) + big)
                         + _server_frame(fws.OP_BINARY, b"\x02" + struct.pack("<Q", 99))
                         + _server_frame(fws.OP_CLOSE, struct.pack("!H", 1000) + b"bye"))
            seen["close_reply"] = _read_client_frame(conn, buf)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    c = fws.FoxgloveClient(lsock.getsockname()[1])
    try:
        assert c.wait_server_info(5)["name"] == "scripted"
        ch = c.wait_topics(["/x"], 5)["/x"]
        c.subscribe({3: ch["id"]})
        with pytest.raises(fws.WebSocketError) as ei:
            c.wait_for(lambda: False, 5, "the server's close")
        assert isinstance(ei.value.__cause__, fws.ConnectionClosed) and ei.value.__cause__.code == 1000
        th.join(5)
        assert seen["protocols"] == ", ".join(fws.SUBPROTOCOLS)
        assert seen["pong"] == (fws.OP_PONG, b"hb")
        assert seen["subscribe"][0] == fws.OP_TEXT
        assert json.loads(seen["subscribe"][1]) == {"op": "subscribe", "subscriptions": [{"id": 3, "channelId": 5}]}
        assert seen["close_reply"] == (fws.OP_CLOSE, struct.pack("!H", 1000))
        m = c.messages[3]
        assert [(x.subscription_id, x.log_time_ns, x.payload) for x in m] == [(3, 12345, small),
                                                                             (3, 2**63 + 7, big)]
        assert c.other == [("time", 99)]
    finally:
        c.close()
        lsock.close()
