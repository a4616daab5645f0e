"""TensorBoard event files without TensorFlow: TFRecord framing and the few fields of the
``Event`` protobuf that scalars, a text summary and the HParams plugin's session records need
(``tensorboard/compat/proto/event.proto``, ``summary.proto``, ``tensor.proto``,
``tensorboard/plugins/hparams/plugin_data.proto``).

A record is: uint64 length, uint32 masked CRC32C of those 8 bytes, the payload, uint32
masked CRC32C of the payload (all little-endian). Every payload is one ``Event``.
"""

from __future__ import annotations

import math
import os
import socket
import struct
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

FILE_VERSION = "brain.Event:2"  # readers use SessionLog.START to purge orphaned steps from v2 on
SESSION_START = 1  # SessionLog.SessionStatus.START
HPARAMS_START_TAG = "_hparams_/session_start_info"  # the tags the HParams plugin reads
HPARAMS_END_TAG = "_hparams_/session_end_info"
HPARAMS_SUCCESS = 1  # hparams api.proto's Status.STATUS_SUCCESS
_DT_FLOAT, _DT_STRING = 1, 7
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


def _string(field: int, text: str) -> bytes:
    return _message(field, text.encode("utf-8"))


def _double(field: int, value: float) -> bytes:
    return _key(field, 1) + struct.pack("<d", value)


def scalar_value(tag: str, value: float) -> bytes:
    """A ``Summary.Value`` with ``tag`` (1) and ``simple_value`` (2, float)."""
    return _string(1, tag) + _key(2, 5) + struct.pack("<f", _float32(float(value)))


def _plugin_value(tag: str, tensor: bytes, plugin: str, content: bytes = b"") -> bytes:
    """A ``Summary.Value`` with ``tag`` (1), ``tensor`` (8) and ``metadata`` (9): a
    ``SummaryMetadata`` whose ``plugin_data`` (1) names the plugin (1) and holds its content (2)."""
    plugin_data = _string(1, plugin) + (_message(2, content) if content else b"")
    return _string(1, tag) + _message(8, tensor) + _message(9, _message(1, plugin_data))


def text_value(tag: str, text: str) -> bytes:
    """A text summary: a scalar ``DT_STRING`` tensor (dtype 1, tensor_shape 2, string_val 8),
    which the Text tab renders as Markdown."""
    return _plugin_value(tag, _key(1, 0) + _varint(_DT_STRING) + _message(2, b"") + _string(8, text), "text")


HParam = str | float | bool


def _protobuf_value(value: HParam) -> bytes:
    """A ``google.protobuf.Value``: number_value (2), string_value (3) or bool_value (4)."""
    if isinstance(value, bool):
        return _key(4, 0) + _varint(int(value))
    if isinstance(value, (int, float)):
        return _double(2, float(value))
    return _string(3, value)


_NULL_TENSOR = _key(1, 0) + _varint(_DT_FLOAT) + _message(2, _message(2, b""))  # shape (0,), as TensorBoard's


def _hparams_value(tag: str, plugin_data: bytes) -> bytes:
    return _plugin_value(tag, _NULL_TENSOR, "hparams", plugin_data)


def session_start_value(hparams: Mapping[str, HParam], start_time: float) -> bytes:
    """The HParams plugin's ``HParamsPluginData`` with a ``session_start_info`` (3): the
    hparams map (1) and start_time_secs (5)."""
    entries = b"".join(_message(1, _string(1, name) + _message(2, _protobuf_value(value)))
                       for name, value in hparams.items())
    return _hparams_value(HPARAMS_START_TAG, _message(3, entries + _double(5, start_time)))


def session_end_value(status: int, end_time: float) -> bytes:
    """``HParamsPluginData`` with a ``session_end_info`` (4): status (1) and end_time_secs (2)."""
    return _hparams_value(HPARAMS_END_TAG, _message(4, _key(1, 0) + _varint(status) + _double(2, end_time)))


def event(wall_time: float, step: int, *, file_version: str | None = None,
          scalars: dict[str, float] | None = None, values: Sequence[bytes] = (),
          session_start: bool = False) -> bytes:
    """An ``Event``: wall_time (1, double), step (2, int64) and one of file_version (3),
    summary (5: the ``scalars``, then the ready-made ``values``) or session_log (7)."""
    out = _double(1, wall_time) + _key(2, 0) + _varint(step)
    if file_version is not None:
        out += _string(3, file_version)
    summary = [scalar_value(tag, v) for tag, v in (scalars or {}).items()] + list(values)
    if summary:
        out += _message(5, b"".join(_message(1, value) for value in summary))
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

    def summary(self, step: int, values: Sequence[bytes]) -> None:
        """One event of ready-made ``Summary.Value``s (``text_value``, ``session_start_value``...)."""
        self._write(event(time.time(), step, values=values))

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
