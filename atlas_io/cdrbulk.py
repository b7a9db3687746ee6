"""Bulk decoding of CDR messages of one type into numpy columns, without a per-message parse.

Purpose
    Messages of one topic mostly share one byte layout (same string and sequence
    lengths). The layout of a representative message is found by walking its type
    definition (from the bag's typestore); every message of the same length whose
    length prefixes equal the representative's is then decoded at once, with numpy
    views at the field offsets. Messages that do not fit are grouped by their own
    layout (walked once per distinct layout).

Assumptions
    Little-endian plain CDR (XCDR1, as ROS 2 writes it): a 4-byte encapsulation header,
    primitives aligned to their size relative to the end of it, strings and sequences
    prefixed by a uint32 count (strings count their terminating NUL).
    Primitive sizes and dtypes are those of ``atlas_io.cdr`` (the one table).
Limitations
    Only top-level fields (and the Header stamp) are extracted; a string array becomes a
    column of tuples of str; a sequence of messages is not handled (``decode`` returns
    None and the caller falls back to per-message parsing).
"""

from __future__ import annotations

import struct

import numpy as np

from atlas_io.cdr import dtype_of, size_of


class Unsupported(Exception):
    pass


def _align(pos: int, n: int) -> int:
    r = (pos - 4) % n
    return pos if r == 0 else pos + n - r


def layout(store, typename: str, data: bytes) -> tuple[dict, list]:
    """Walk one message: ({field: (offset, basetype, count, is_scalar)}, [prefix offsets]).

    String fields are (offset, "string", nbytes_without_nul, True); string arrays
    (((offset, nbytes_without_nul), ...), "strings", count, False).
    """
    fields, prefixes = {}, []

    def walk(tname, pos, top):
        for name, (node, arg) in store.fielddefs[tname][1]:
            key = name
            if node == 2:  # NAME: nested message
                if top and arg == "std_msgs/msg/Header":
                    pos = _align(pos, 4)
                    fields["_stamp"] = (pos, "stamp", 1, True)
                    pos = walk(arg, pos, False)
                    continue
                pos = walk(arg, pos, False)
                continue
            if node == 1:  # BASE
                t = arg[0]
                if t == "string":
                    pos = _align(pos, 4)
                    (n,) = struct.unpack_from("<I", data, pos)
                    prefixes.append(pos)
                    if top:
                        fields[key] = (pos + 4, "string", max(n - 1, 0), True)
                    pos += 4 + n
                else:
                    pos = _align(pos, size_of(t))
                    if top:
                        fields[key] = (pos, t, 1, True)
                    pos += size_of(t)
                continue
            (enode, earg), length = arg
            if enode != 1:
                raise Unsupported(f"{tname}.{name}")
            t = earg[0]
            if t == "string":  # array / sequence of strings
                if node == 4:
                    pos = _align(pos, 4)
                    (length,) = struct.unpack_from("<I", data, pos)
                    prefixes.append(pos)
                    pos += 4
                elements = []
                for _ in range(int(length)):
                    pos = _align(pos, 4)
                    (k,) = struct.unpack_from("<I", data, pos)
                    prefixes.append(pos)
                    elements.append((pos + 4, max(k - 1, 0)))
                    pos += 4 + k
                if top:
                    fields[key] = (tuple(elements), "strings", int(length), False)
                continue
            if node == 4:  # SEQUENCE
                pos = _align(pos, 4)
                (length,) = struct.unpack_from("<I", data, pos)
                prefixes.append(pos)
                pos += 4
            if length:
                pos = _align(pos, size_of(t))
            if top:
                fields[key] = (pos, t, int(length), False)
            pos += size_of(t) * int(length)
        return pos

    end = walk(typename, 4, True)
    if end > len(data):
        raise Unsupported("layout past the end of the message")
    return fields, prefixes


def _strings(buf: np.ndarray, off: int, nbytes: int) -> np.ndarray:
    """The string of ``nbytes`` bytes at ``off`` of every row, decoded once per distinct value."""
    n = buf.shape[0]
    if not nbytes:
        return np.full(n, "", dtype=object)
    distinct, inverse = np.unique(buf[:, off : off + nbytes], axis=0, return_inverse=True)
    text = np.array([bytes(r).decode("utf-8", "replace") for r in distinct], dtype=object)
    return text[inverse.reshape(-1)]


def _extract(buf: np.ndarray, spec) -> np.ndarray:
    off, t, count, scalar = spec
    n = buf.shape[0]
    if t == "stamp":
        sec = buf[:, off : off + 4].copy().view("<i4")[:, 0].astype(np.int64)
        nsec = buf[:, off + 4 : off + 8].copy().view("<u4")[:, 0].astype(np.int64)
        return sec * 1_000_000_000 + nsec
    if t == "string":
        return _strings(buf, off, count)
    if t == "strings":
        rows = list(zip(*(_strings(buf, o, k) for o, k in off))) if count else [()] * n
        out = np.empty(n, dtype=object)
        for i, row in enumerate(rows):  # element by element: a tuple per cell, not a 2-D array
            out[i] = row
        return out
    size = size_of(t)
    cols = buf[:, off : off + size * count].copy().view(dtype_of(t))
    return cols[:, 0] if scalar else cols.reshape(n, count)


def decode(store, typename: str, raws: list[bytes], wanted: tuple[str, ...]) -> dict | None:
    """Columns of ``wanted`` fields plus ``t_ns`` (header stamp) of every message, or None.

    Returns None when the type cannot be bulk decoded (the caller parses per message).
    Variable-length numeric fields that differ between layouts are NaN-padded.
    """
    n = len(raws)
    if n == 0:
        return None
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
    groups: list[tuple[np.ndarray, dict]] = []
    try:
        pending = np.arange(n)
        while pending.size:
            i0 = int(pending[0])
            fields, prefixes = layout(store, typename, raws[i0])
            same_len = pending[lengths[pending] == lengths[i0]]
            buf = np.frombuffer(b"".join(raws[i] for i in same_len), dtype=np.uint8).reshape(len(same_len), -1)
            ok = np.ones(len(same_len), bool)
            ref = buf[0]
            for p in prefixes:
                ok &= np.all(buf[:, p : p + 4] == ref[p : p + 4], axis=1)
            members = same_len[ok]
            cols = {f: _extract(buf[ok], fields[f]) for f in wanted if f in fields}
            if "_stamp" in fields:
                cols["t_ns"] = _extract(buf[ok], fields["_stamp"])
            groups.append((members, cols))
            pending = np.setdiff1d(pending, members, assume_unique=True)
    except (Unsupported, KeyError, struct.error):
        return None
    if "t_ns" not in groups[0][1]:
        return None
    out = {}
    for f in ["t_ns"] + [w for w in wanted if w in groups[0][1]]:
        parts = [(m, c[f]) for m, c in groups if f in c]
        first = parts[0][1]
        if first.dtype == object or first.ndim == 1:
            dt = object if first.dtype == object else np.result_type(*[p.dtype for _, p in parts])
            col = np.empty(n, dtype=dt)
            for m, v in parts:
                col[m] = v
        else:
            width = max(v.shape[1] for _, v in parts)
            if all(v.shape[1] == width for _, v in parts) and first.dtype != np.float64:
                col = np.zeros((n, width), dtype=first.dtype)
            else:
                col = np.full((n, width), np.nan)
            for m, v in parts:
                col[m, : v.shape[1]] = v
        out[f] = col
    return out
