"""The commit record of a trajectory file: how many rows are committed, and the run's changing attributes.

A run's file is laid out in full before its first segment (`TrajectoryFile.create` with a `layout`): every dataset
is contiguous, allocated at creation and filled with NaN, so writing a segment changes raw data in place and never
HDF5's own metadata (no resize, no new chunk, no B-tree node, no attribute). What changes during a run (the number
of committed rows, `status`, `wall_time`, the step counters, the rheology summary) lives in one small dataset,
`commit/record` `(2, SLOT_BYTES)` uint8 (in a group of its own, out of the way of netCDF readers): two slots,
each `[length (4 bytes LE)][CRC-32 (4 bytes LE)][JSON]`, the JSON with a sequence number `seq`. A commit writes
the slot the previous one did not use, after the rows it claims were written, flushed and fsynced; a reader
takes the valid slot (length in range, checksum right) with the larger `seq`. A write torn anywhere therefore
leaves the previous commit readable, and rows beyond `committed_rows` are never trusted.
"""

from __future__ import annotations

import json
import zlib

import numpy as np

RECORD = "commit/record"
"""Name of the commit record dataset."""
SLOT_BYTES = 4096
"""Bytes per slot (the JSON of one commit must fit; long statuses are shortened)."""
_HEADER = 8
_MAX_STATUS = 1500


def encode_slot(state: dict) -> np.ndarray:
    """One slot `(SLOT_BYTES,)` uint8 holding `state` (JSON-able; `status` shortened to fit)."""
    state = dict(state)
    if isinstance(state.get("status"), str) and len(state["status"]) > _MAX_STATUS:
        state["status"] = state["status"][: _MAX_STATUS - 1] + "…"
    body = json.dumps(state, sort_keys=True).encode()
    if len(body) > SLOT_BYTES - _HEADER:
        raise ValueError(f"A commit record holds at most {SLOT_BYTES - _HEADER} bytes of JSON, got {len(body)}.")
    out = np.zeros(SLOT_BYTES, np.uint8)
    header = len(body).to_bytes(4, "little") + zlib.crc32(body).to_bytes(4, "little")
    out[:_HEADER] = np.frombuffer(header, np.uint8)
    out[_HEADER : _HEADER + len(body)] = np.frombuffer(body, np.uint8)
    return out


def decode_slot(slot) -> dict | None:
    """The state in one slot, or None when the slot is empty or not intact (torn, never written)."""
    raw = np.asarray(slot, np.uint8).tobytes()
    length = int.from_bytes(raw[:4], "little")
    if not 0 < length <= len(raw) - _HEADER:
        return None
    body = raw[_HEADER : _HEADER + length]
    if zlib.crc32(body) != int.from_bytes(raw[4:_HEADER], "little"):
        return None
    try:
        state = json.loads(body)
    except ValueError:
        return None
    return state if isinstance(state, dict) and isinstance(state.get("seq"), int) else None


def latest(slots) -> tuple[int, dict] | None:
    """`(slot index, state)` of the newest intact slot of a record `(2, SLOT_BYTES)`, or None if neither is."""
    found = [(s["seq"], i, s) for i, s in enumerate(decode_slot(row) for row in np.asarray(slots)) if s is not None]
    if not found:
        return None
    _, i, state = max(found, key=lambda item: item[0])
    return i, state
