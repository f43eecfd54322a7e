"""A minimal, dependency-free Foxglove WebSocket client for the tests (loopback only).

Two layers:

* ``WebSocket``: the client side of RFC 6455 over a plain ``socket``: the HTTP/1.1 upgrade
  handshake (``Sec-WebSocket-Key`` / ``-Accept`` checked, the server must select one of the
  offered subprotocols), masked client frames, server frames with 7/16/64-bit payload lengths,
  fragmented messages (continuation frames, control frames interleaved), ping answered with pong,
  close answered with close. Only loopback addresses are accepted.
* ``FoxgloveClient``: the client side of the Foxglove WebSocket protocol v1
  (foxglove/ws-protocol docs/spec.md): ``serverInfo``,
  ``status``, ``advertise`` / ``unadvertise`` (JSON text messages), ``subscribe`` /
  ``unsubscribe`` (sent), binary Message Data (opcode 0x01, uint32 LE subscription id, uint64 LE
  receive timestamp in ns, payload) and Time (opcode 0x02, uint64 LE ns). A background thread
  reads everything the server sends as fast as it comes (the server drops the oldest data
  messages of a client that falls behind its backlog).

Subprotocol: the spec names it ``foxglove.websocket.v1``, but the foxglove-sdk server (0.30.3,
like foxglove_bridge >= 3) only accepts ``foxglove.sdk.v1`` (same messages under a new name) and
answers a client that offers only the old name with HTTP 400. The client therefore offers both,
as the Foxglove app does, and speaks the same v1 messages whichever the server selects.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import ipaddress
import json
import os
import socket
import struct
import threading
import time

WS_GUID = b"258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")

OP_CONT, OP_TEXT, OP_BINARY, OP_CLOSE, OP_PING, OP_PONG = 0x0, 0x1, 0x2, 0x8, 0x9, 0xA
FOX_MESSAGE_DATA, FOX_TIME = 0x01, 0x02


class WebSocketError(RuntimeError):
    """Handshake failure or a protocol violation by the server."""


class ConnectionClosed(WebSocketError):
    """The server closed the connection (``code``, ``reason``) or the socket ended."""

    def __init__(self, code=None, reason=""):
        super().__init__(f"connection closed (code {code}, reason {reason!r})")
        self.code, self.reason = code, reason


def _mask(data: bytes, key: bytes) -> bytes:
    n = len(data)
    if not n:
        return b""
    k = (key * (n // 4 + 1))[:n]
    return (int.from_bytes(data, "little") ^ int.from_bytes(k, "little")).to_bytes(n, "little")


def _check_loopback(host: str) -> None:
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = host == "localhost"
    if not ok:
        raise ValueError(f"this test client only connects to loopback addresses, not {host!r}")


class WebSocket:
    """One client connection (RFC 6455), blocking reads, thread-safe sends."""

    def __init__(self, host: str, port: int, path: str = "/", subprotocols=SUBPROTOCOLS,
                 timeout: float = 10.0):
        _check_loopback(host)
        self.sock = socket.create_connection((host, port), timeout=timeout)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._buf = bytearray()
        self._send_lock = threading.Lock()
        self.closed = False
        self.close_code = None
        try:
            self.response_headers = self._handshake(host, port, path, tuple(subprotocols))
        except BaseException:
            self.sock.close()
            raise
        self.subprotocol = self.response_headers.get("sec-websocket-protocol")

    # ------------------------------------------------------------------ handshake
    def _handshake(self, host, port, path, subprotocols) -> dict:
        key = base64.b64encode(os.urandom(16)).decode()
        lines = [f"GET {path} HTTP/1.1", f"Host: {host}:{port}", "Upgrade: websocket",
                 "Connection: Upgrade", f"Sec-WebSocket-Key: {key}", "Sec-WebSocket-Version: 13"]
        if subprotocols:
            lines.append(f"Sec-WebSocket-Protocol: {', '.join(subprotocols)}")
        self.sock.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        while b"\r\n\r\n" not in self._buf:
            self._fill()
            if len(self._buf) > 65536:
                raise WebSocketError("handshake response too long")
        head, _, rest = bytes(self._buf).partition(b"\r\n\r\n")
        self._buf = bytearray(rest)  # the server may send its first frames right behind it
        status, *header_lines = head.decode("latin-1").split("\r\n")
        parts = status.split(" ", 2)
        if len(parts) < 2 or parts[1] != "101":
            raise WebSocketError(f"upgrade refused: {status!r}")
        headers = {}
        for h in header_lines:
            name, _, value = h.partition(":")
            headers[name.strip().lower()] = value.strip()
        if headers.get("upgrade", "").lower() != "websocket" or \
                "upgrade" not in headers.get("connection", "").lower():
            raise WebSocketError(f"not a websocket upgrade: {headers}")
        accept = base64.b64encode(hashlib.sha1(key.encode() + WS_GUID).digest()).decode()
        if headers.get("sec-websocket-accept") != accept:
            raise WebSocketError(f"bad Sec-WebSocket-Accept {headers.get('sec-websocket-accept')!r}")
        if subprotocols and headers.get("sec-websocket-protocol") not in subprotocols:
            raise WebSocketError(f"server did not select one of the subprotocols {subprotocols}: "
                                 f"{headers.get('sec-websocket-protocol')!r}")
        return headers

    # ------------------------------------------------------------------ reading
    def _fill(self) -> None:
        chunk = self.sock.recv(1 << 16)
        if not chunk:
            self.closed = True
            raise ConnectionClosed(self.close_code, "socket closed")
        self._buf += chunk

    def _read(self, n: int) -> bytes:
        while len(self._buf) < n:
            self._fill()
        out = bytes(self._buf[:n])
        del self._buf[:n]
        return out

    def _read_frame(self) -> tuple:
        b0, b1 = self._read(2)
        fin, rsv, opcode = b0 & 0x80, b0 & 0x70, b0 & 0x0F
        if rsv:
            raise WebSocketError(f"reserved bits set without a negotiated extension: {b0:#x}")
        masked, n = b1 & 0x80, b1 & 0x7F
        if n == 126:
            (n,) = struct.unpack("!H", self._read(2))
        elif n == 127:
            (n,) = struct.unpack("!Q", self._read(8))
            if n >> 63:
                raise WebSocketError("64-bit payload length with the top bit set")
        key = self._read(4) if masked else None
        payload = self._read(n)
        if masked:  # servers must not mask (RFC 6455 5.1); tolerate it anyway
            payload = _mask(payload, key)
        if opcode >= 0x8 and (not fin or n > 125):
            raise WebSocketError(f"fragmented or oversized control frame (opcode {opcode:#x})")
        return bool(fin), opcode, payload

    def recv(self) -> tuple:
        """The next data message: (OP_TEXT | OP_BINARY, bytes). Answers ping, handles close."""
        msg_op, parts = None, []
        while True:
            fin, opcode, payload = self._read_frame()
            if opcode == OP_PING:
                self._send_frame(OP_PONG, payload)
                continue
            if opcode == OP_PONG:
                continue
            if opcode == OP_CLOSE:
                code = struct.unpack("!H", payload[:2])[0] if len(payload) >= 2 else None
                reason = payload[2:].decode("utf-8", "replace")
                self.close_code = code
                if not self.closed:
                    try:
                        self._send_frame(OP_CLOSE, payload[:2])
                    except OSError:
                        pass
                self.closed = True
                raise ConnectionClosed(code, reason)
            if opcode == OP_CONT:
                if msg_op is None:
                    raise WebSocketError("continuation frame without a started message")
            elif opcode in (OP_TEXT, OP_BINARY):
                if msg_op is not None:
                    raise WebSocketError("new data frame inside a fragmented message")
                msg_op = opcode
            else:
                raise WebSocketError(f"unknown opcode {opcode:#x}")
            parts.append(payload)
            if fin:
                return msg_op, b"".join(parts)

    # ------------------------------------------------------------------ sending
    def _send_frame(self, opcode: int, payload: bytes = b"", fin: bool = True) -> None:
        n = len(payload)
        head = bytes([(0x80 if fin else 0) | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 1 << 16:
            head += bytes([0x80 | 126]) + struct.pack("!H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack("!Q", n)
        key = os.urandom(4)  # every client frame is masked (RFC 6455 5.3)
        with self._send_lock:
            self.sock.sendall(head + key + _mask(payload, key))

    def send_text(self, text: str) -> None:
        self._send_frame(OP_TEXT, text.encode())

    def send_binary(self, data: bytes) -> None:
        self._send_frame(OP_BINARY, bytes(data))

    def ping(self, data: bytes = b"") -> None:
        self._send_frame(OP_PING, data)

    def close(self, code: int = 1000, reason: str = "") -> None:
        if not self.closed:
            try:
                self._send_frame(OP_CLOSE, struct.pack("!H", code) + reason.encode())
            except OSError:
                pass
            self.closed = True
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


# ---------------------------------------------------------------------- Foxglove protocol v1
@dataclasses.dataclass(frozen=True)
class MessageData:
    subscription_id: int
    log_time_ns: int
    payload: bytes
    received_ns: int  # client wall clock when the frame was read


def parse_binary(data: bytes):
    """A binary server message -> ('messageData', MessageData) | ('time', ns) | (opcode, bytes)."""
    if not data:
        raise WebSocketError("empty binary message")
    op = data[0]
    if op == FOX_MESSAGE_DATA:
        if len(data) < 13:
            raise WebSocketError(f"messageData of {len(data)} bytes (header is 13)")
        sub_id, t_ns = struct.unpack_from("<IQ", data, 1)
        return "messageData", MessageData(sub_id, t_ns, data[13:], time.time_ns())
    if op == FOX_TIME:
        return "time", struct.unpack_from("<Q", data, 1)[0]
    return op, data[1:]


class FoxgloveClient:
    """Connects, collects serverInfo / advertise / status / messageData in a reader thread."""

    def __init__(self, port: int, host: str = "127.0.0.1", timeout: float = 10.0,
                 subprotocols=SUBPROTOCOLS):
        self.ws = WebSocket(host, port, subprotocols=subprotocols, timeout=timeout)
        self.ws.sock.settimeout(None)  # the reader thread blocks; close() unblocks it
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}  # channel id -> advertised channel
        self.status: list[dict] = []
        self.other: list = []  # any other server message (op, body)
        self.messages: dict[int, list[MessageData]] = {}  # subscription id -> frames in order
        self.subscriptions: dict[int, int] = {}  # subscription id -> channel id
        self.error: BaseException | None = None
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read_loop, name="foxglove-ws-reader",
                                        daemon=True)
        self._reader.start()

    def _read_loop(self) -> None:
        try:
            while True:
                op, data = self.ws.recv()
                with self._cond:
                    if op == OP_TEXT:
                        self._on_json(json.loads(data))
                    else:
                        kind, body = parse_binary(data)
                        if kind == "messageData":
                            self.messages.setdefault(body.subscription_id, []).append(body)
                        else:
                            self.other.append((kind, body))
                    self._cond.notify_all()
        except BaseException as e:  # noqa: BLE001 - handed to the waiting thread
            with self._cond:
                self.error = e
                self._cond.notify_all()

    def _on_json(self, msg: dict) -> None:
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["id"]] = ch
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(cid, None)
        elif op == "status":
            self.status.append(msg)
        else:
            self.other.append((op, msg))

    def wait_for(self, cond, timeout: float, what: str = "condition"):
        """Block until ``cond()`` (evaluated under the reader's lock) is truthy; returns it."""
        end = time.monotonic() + timeout
        with self._cond:
            while True:
                v = cond()
                if v:
                    return v
                if self.error is not None:
                    raise WebSocketError(f"connection failed while waiting for {what}") from self.error
                left = end - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"timeout after {timeout} s waiting for {what}")
                self._cond.wait(left)

    def wait_server_info(self, timeout: float = 10.0) -> dict:
        return self.wait_for(lambda: self.server_info, timeout, "serverInfo")

    def wait_topics(self, topics, timeout: float = 10.0) -> dict:
        """topic -> advertised channel, once every topic of ``topics`` is advertised."""
        want = set(topics)

        def ready():
            by_topic = {ch["topic"]: ch for ch in self.channels.values()}
            return by_topic if want <= set(by_topic) else None
        return self.wait_for(ready, timeout, f"advertise of {sorted(want)}")

    def subscribe(self, subs: dict) -> None:
        """``{subscription id: channel id}``; ids are the client's choice."""
        with self._cond:
            self.subscriptions.update(subs)
        self.ws.send_text(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": int(s), "channelId": int(c)} for s, c in subs.items()]}))

    def unsubscribe(self, sub_ids) -> None:
        self.ws.send_text(json.dumps({"op": "unsubscribe", "subscriptionIds": [int(s) for s in sub_ids]}))
        with self._cond:
            for s in sub_ids:
                self.subscriptions.pop(s, None)

    def send_json(self, msg: dict) -> None:
        self.ws.send_text(json.dumps(msg))

    def count(self, sub_id: int) -> int:
        with self._cond:
            return len(self.messages.get(sub_id, ()))

    def close(self) -> None:
        self.ws.close()
        self._reader.join(5)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
