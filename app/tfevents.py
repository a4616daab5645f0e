"""TensorBoard event files without TensorFlow: TFRecord framing and the few fields of the
``Event`` protobuf that scalars need (``tensorboard/compat/proto/event.proto``).

A record is: uint64 length, uint32 masked CRC32C of those 8 bytes, the payload, uint32
masked CRC32C of the payload (all little-endian). Every payload is one ``Event``.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time
from pathlib import Path

FILE_VERSION = "brain.Event:2"  # readers use SessionLog.START to purge orphaned steps from v2 on
SESSION_START = 1  # SessionLog.SessionStatus.START
_FLOAT32_MAX = 3.4028234663852886e38


def _crc32c_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1  # Castagnoli, reflected
        table.append(crc)
    return table


_TABLE = _crc32c_table()


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc = _TABLE[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def masked_crc32c(data: bytes) -> int:
    crc = crc32c(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def tfrecord(payload: bytes) -> bytes:
    length = struct.pack("<Q", len(payload))
    return (length + struct.pack("<I", masked_crc32c(length))
            + payload + struct.pack("<I", masked_crc32c(payload)))


# -- protobuf, the subset written here -------------------------------------------------------

def _varint(value: int) -> bytes:
    value &= 0xFFFFFFFFFFFFFFFF  # int64 as protobuf sends it: two's complement
    out = bytearray()
    while value > 0x7F:
        out.append(value & 0x7F | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


def _key(field: int, wire_type: int) -> bytes:
    return _varint(field << 3 | wire_type)


def _message(field: int, body: bytes) -> bytes:
    return _key(field, 2) + _varint(len(body)) + body


def _float32(value: float) -> float:
    """struct refuses doubles beyond float32's range; TensorBoard shows them as ±inf."""
    if math.isfinite(value) and abs(value) > _FLOAT32_MAX:
        return math.copysign(math.inf, value)
    return value


def scalar_value(tag: str, value: float) -> bytes:
    """A ``Summary.Value`` with ``tag`` (1) and ``simple_value`` (2, float)."""
    return _message(1, tag.encode("utf-8")) + _key(2, 5) + struct.pack("<f", _float32(float(value)))


def event(wall_time: float, step: int, *, file_version: str | None = None,
          scalars: dict[str, float] | None = None, session_start: bool = False) -> bytes:
    """An ``Event``: wall_time (1, double), step (2, int64) and one of file_version (3),
    summary (5) or session_log (7)."""
    out = _key(1, 1) + struct.pack("<d", wall_time) + _key(2, 0) + _varint(step)
    if file_version is not None:
        out += _message(3, file_version.encode("utf-8"))
    if scalars:
        out += _message(5, b"".join(_message(1, scalar_value(tag, v)) for tag, v in scalars.items()))
    if session_start:
        out += _message(7, _key(1, 0) + _varint(SESSION_START))
    return out


# -- files -----------------------------------------------------------------------------------

def _stamp(name: str) -> int:
    try:
        return int(name.split(".")[3])
    except (IndexError, ValueError):
        return 0


def new_event_file_path(folder: Path) -> Path:
    """``events.out.tfevents.<time>.<host>.<pid>``, named to sort after every event file already
    in ``folder``: readers take a run's files in name order, and a resumed run's file must come
    after the file it continues."""
    newest = max((_stamp(p.name) for p in folder.glob("events.out.tfevents.*")), default=0)
    stamp = max(int(time.time()), newest + 1)
    return folder / f"events.out.tfevents.{stamp:010d}.{socket.gethostname()}.{os.getpid()}"


class EventFile:
    """One new event file in ``folder``; every record is written whole, so a reader (or a
    process killed mid-run) sees at most a truncated last record, which readers skip."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.path = new_event_file_path(folder)
        self._file = open(self.path, "xb")
        self._write(event(time.time(), 0, file_version=FILE_VERSION))

    def _write(self, payload: bytes) -> None:
        self._file.write(tfrecord(payload))

    def scalars(self, step: int, values: dict[str, float]) -> None:
        self._write(event(time.time(), step, scalars=values))

    def session_start(self, step: int) -> None:
        """TensorBoard drops every point already read at ``step`` or later (a restart)."""
        self._write(event(time.time(), step, session_start=True))

    def flush(self, *, durable: bool = False) -> None:
        self._file.flush()
        if durable:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed:
            try:
                self.flush(durable=True)
            finally:
                self._file.close()
