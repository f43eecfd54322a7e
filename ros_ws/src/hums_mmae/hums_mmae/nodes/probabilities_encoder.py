"""Serialized CDR of hums_interfaces/HypothesisProbabilities, built without a message object.

The MMAE node publishes one of these per sample (692/s at 128 samples/rev with every sensor).
Filling a Python message and letting rclpy convert and serialize it cost ~60 us of the node's
~0.3 ms per sample; this encoder writes the same bytes (checked byte for byte against
``rclpy.serialization.serialize_message`` in tests/ros/test_messages.py) from a template:
everything up to the arrays is fixed for a node (frame id, hypothesis names) except the stamp and
the four indices. ROS-free (numpy and struct only); ``publisher.publish(bytes)`` sends it raw.

Layout (plain little-endian CDR, alignment relative to the end of the 4-byte encapsulation):
Header{stamp{int32 sec, uint32 nanosec}, string frame_id}, uint32 run, revolution, sample, phase,
string[] hypothesis_names, float64[] probabilities, log_likelihoods, normalized_residuals,
uint32 channels_used, bool rejected, string reject_reason.
"""

from __future__ import annotations

import struct

import numpy as np

_ENCAP = b"\x00\x01\x00\x00"


class _Buf:
    """Append-only CDR buffer; positions are relative to the payload start (after _ENCAP)."""

    def __init__(self):
        self.b = bytearray()

    def align(self, n: int) -> None:
        r = len(self.b) % n
        if r:
            self.b += b"\0" * (n - r)

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += struct.pack("<I", v)

    def string(self, s: str) -> None:
        raw = s.encode() + b"\0"
        self.u32(len(raw))
        self.b += raw

    def doubles(self, a) -> None:
        a = np.ascontiguousarray(a, dtype="<f8").reshape(-1)
        self.u32(a.size)
        if a.size:
            self.align(8)
            self.b += a.tobytes()


class ProbabilitiesEncoder:
    """``encode(...)`` -> bytes of one HypothesisProbabilities for a fixed frame and bank."""

    def __init__(self, frame_id: str, hypothesis_names):
        self.names = list(hypothesis_names)
        self.n_hyp = len(self.names)
        head = _Buf()
        head.string(frame_id)
        head.align(4)  # the uint32 indices (head starts at payload offset 8)
        self._after_stamp = bytes(head.b)  # starts at payload offset 8 (4-aligned)
        # the names follow four uint32 indices; their offset is fixed, so is their encoding
        names = _Buf()
        names.b += b"\0" * (8 + len(self._after_stamp) + 16)
        start = len(names.b)
        names.u32(len(self.names))
        for n in self.names:
            names.string(n)
        self._names = bytes(names.b[start:])
        self._arrays_at = len(names.b)  # payload offset where the probabilities' count starts
        # with J doubles in each array (the node's case) the three arrays sit at fixed offsets:
        # the bytes between them (counts, alignment) are fixed, and after them only the reason
        # string varies; ``encode`` then joins fixed pieces and the arrays' bytes
        lay = _Buf()
        lay.b += b"\0" * self._arrays_at
        self._gaps = []
        for _ in range(3):
            at = len(lay.b)
            lay.u32(self.n_hyp)
            if self.n_hyp:
                lay.align(8)
            self._gaps.append(bytes(lay.b[at:]))
            lay.b += b"\0" * (8 * self.n_hyp)
        self._tail_at = len(lay.b)
        self._tails: dict = {}  # reject reason -> its bytes after the arrays' end
        self._stamp = struct.Struct("<iI")
        self._indices = struct.Struct("<IIII")
        self._used = struct.Struct("<I?")

    def encode(self, stamp_ns: int, run: int, revolution: int, sample: int, phase: int,
               probabilities, log_likelihoods, normalized_residuals, channels_used: int,
               rejected: bool, reject_reason: str = "") -> bytes:
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        if not 0 <= sec < 2**31:
            raise ValueError(f"stamp must be in [0, 2^31 s) as ns, got {stamp_ns}")
        arrays = [np.ascontiguousarray(a, dtype="<f8").reshape(-1)
                  for a in (probabilities, log_likelihoods, normalized_residuals)]
        if all(a.size == self.n_hyp for a in arrays):
            tail = self._tails.get(reject_reason)
            if tail is None:  # u32 channels_used, bool rejected at the arrays' end, the string
                t = _Buf()
                t.b += b"\0" * (self._tail_at + 5)
                t.string(reject_reason)
                tail = self._tails[reject_reason] = bytes(t.b[self._tail_at + 5:])
            g0, g1, g2 = self._gaps
            return b"".join((_ENCAP, self._stamp.pack(sec, nsec), self._after_stamp,
                             self._indices.pack(run, revolution, sample, phase), self._names,
                             g0, arrays[0].tobytes(), g1, arrays[1].tobytes(), g2,
                             arrays[2].tobytes(), self._used.pack(int(channels_used),
                                                                  bool(rejected)), tail))
        return self._encode_general(sec, nsec, run, revolution, sample, phase, arrays,
                                    channels_used, rejected, reject_reason)

    def _encode_general(self, sec, nsec, run, revolution, sample, phase, arrays, channels_used,
                        rejected, reject_reason) -> bytes:
        """Any array lengths, field by field (the reference of ``encode``'s joined pieces)."""
        probabilities, log_likelihoods, normalized_residuals = arrays
        out = _Buf()
        out.b += b"\0" * self._arrays_at  # placeholder for the fixed prefix (same length)
        for a in (probabilities, log_likelihoods, normalized_residuals):
            out.doubles(a)
        out.u32(int(channels_used))
        out.b += b"\x01" if rejected else b"\x00"
        out.string(reject_reason)
        prefix = b"".join((struct.pack("<iI", sec, nsec), self._after_stamp,
                           struct.pack("<IIII", run, revolution, sample, phase), self._names))
        out.b[: len(prefix)] = prefix
        return _ENCAP + bytes(out.b)
