"""Protobuf wire format, top level only, into numpy arrays.

The big messages of an itzdem log (`/specimen`, `/particles`, `/bonds`) are structs of packed
arrays. Parsing them with the generic protobuf classes and then converting each repeated field
to numpy costs one Python object per value; here each packed field becomes one
`numpy.frombuffer` (fixed-width types) or one vectorised varint decode, guided by the message's
descriptor from the file's own FileDescriptorSet, so new or renamed fields need no change here.
Sub-messages and strings are returned as bytes / str for the caller.
"""
from __future__ import annotations

import numpy as np
from google.protobuf.descriptor import FieldDescriptor as FD

_FIXED = {
    FD.TYPE_DOUBLE: "<f8",
    FD.TYPE_FLOAT: "<f4",
    FD.TYPE_FIXED64: "<u8",
    FD.TYPE_SFIXED64: "<i8",
    FD.TYPE_FIXED32: "<u4",
    FD.TYPE_SFIXED32: "<i4",
}
_VARINT = {
    FD.TYPE_UINT64: np.uint64,
    FD.TYPE_UINT32: np.uint32,
    FD.TYPE_INT64: np.int64,
    FD.TYPE_INT32: np.int32,
    FD.TYPE_ENUM: np.int32,
    FD.TYPE_BOOL: np.bool_,
    FD.TYPE_SINT32: np.int32,
    FD.TYPE_SINT64: np.int64,
}
_ZIGZAG = (FD.TYPE_SINT32, FD.TYPE_SINT64)


def is_repeated(field) -> bool:
    """Whether a field is repeated (`is_repeated` since protobuf 5.29, `label` before)."""
    r = getattr(field, "is_repeated", None)
    if r is None:
        return field.label == FD.LABEL_REPEATED
    return r() if callable(r) else bool(r)


def read_varint(buf, pos: int):
    """One varint at `pos` of `buf`: (value, position after it)."""
    result = 0
    shift = 0
    while True:
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise ValueError("varint longer than 10 bytes")


def varints(raw: np.ndarray) -> np.ndarray:
    """Decodes a packed run of varints (uint8 array) into uint64, vectorised."""
    if raw.size == 0:
        return np.zeros(0, np.uint64)
    cont = raw >= 0x80
    if not cont.any():
        return raw.astype(np.uint64)
    if cont[-1]:
        raise ValueError("packed varints end inside a value")
    ends = np.flatnonzero(~cont)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    lens = ends - starts + 1
    out = (raw[starts] & 0x7F).astype(np.uint64)
    for k in range(1, int(lens.max())):
        m = lens > k
        out[m] |= (raw[starts[m] + k] & 0x7F).astype(np.uint64) << np.uint64(7 * k)
    return out


def _cast_varints(v: np.ndarray, ftype: int) -> np.ndarray:
    if ftype in _ZIGZAG:
        s = (v >> np.uint64(1)).astype(np.int64) ^ -(v & np.uint64(1)).astype(np.int64)
        return s.astype(_VARINT[ftype])
    if ftype in (FD.TYPE_INT64, FD.TYPE_INT32, FD.TYPE_ENUM):
        return v.view(np.int64).astype(_VARINT[ftype])
    return v.astype(_VARINT[ftype])


def _scalar_varint(v: int, ftype: int):
    if ftype in _ZIGZAG:
        return (v >> 1) ^ -(v & 1)
    if ftype in (FD.TYPE_INT64, FD.TYPE_INT32, FD.TYPE_ENUM) and v >= 1 << 63:
        return v - (1 << 64)
    if ftype == FD.TYPE_BOOL:
        return bool(v)
    return v


def _default(field):
    if is_repeated(field):
        if field.type in _FIXED:
            return np.zeros(0, _FIXED[field.type])
        if field.type in _VARINT:
            return np.zeros(0, _VARINT[field.type])
        return []
    if field.type == FD.TYPE_STRING:
        return ""
    if field.type == FD.TYPE_BYTES:
        return b""
    if field.type == FD.TYPE_MESSAGE:
        return None
    if field.type in (FD.TYPE_DOUBLE, FD.TYPE_FLOAT):
        return 0.0
    if field.type == FD.TYPE_BOOL:
        return False
    return 0


def decode_columns(buf, descriptor, start: int = 0, end: int | None = None) -> dict:
    """Decodes the top-level fields of one message in `buf[start:end]` by field number.

    Returns {field name: value}: packed numeric arrays as numpy arrays (views into `buf`,
    read-only), scalars as Python numbers, strings as str, bytes as bytes, sub-messages as raw
    bytes (a list for repeated ones). Absent fields get their protobuf default. Unknown field
    numbers are skipped.
    """
    if end is None:
        end = len(buf)
    fields = descriptor.fields_by_number
    out = {f.name: _default(f) for f in descriptor.fields}
    unpacked: dict = {}
    pos = start
    u8 = None
    while pos < end:
        key, pos = read_varint(buf, pos)
        num, wt = key >> 3, key & 7
        f = fields.get(num)
        if wt == 0:
            v, pos = read_varint(buf, pos)
            if f is not None:
                v = _scalar_varint(v, f.type)
                if is_repeated(f):
                    unpacked.setdefault(f.name, []).append(v)
                else:
                    out[f.name] = v
        elif wt == 1 or wt == 5:
            n = 8 if wt == 1 else 4
            if f is not None:
                dt = _FIXED.get(f.type, "<u8" if wt == 1 else "<u4")
                v = np.frombuffer(buf, dt, 1, pos)[0].item()
                if is_repeated(f):
                    unpacked.setdefault(f.name, []).append(v)
                else:
                    out[f.name] = v
            pos += n
        elif wt == 2:
            ln, pos = read_varint(buf, pos)
            a, pos = pos, pos + ln
            if pos > end:
                raise ValueError(f"field {num} runs past the end of the message")
            if f is None:
                continue
            t = f.type
            if t == FD.TYPE_STRING:
                out[f.name] = bytes(buf[a:pos]).decode("utf-8")
            elif t == FD.TYPE_BYTES:
                out[f.name] = bytes(buf[a:pos])
            elif t == FD.TYPE_MESSAGE:
                if is_repeated(f):
                    out[f.name].append(bytes(buf[a:pos]))
                else:
                    out[f.name] = bytes(buf[a:pos])
            elif t in _FIXED:
                dt = np.dtype(_FIXED[t])
                if ln % dt.itemsize:
                    raise ValueError(f"packed field {f.name}: {ln} bytes")
                arr = np.frombuffer(buf, dt, ln // dt.itemsize, a)
                prev = out[f.name]
                out[f.name] = arr if prev.size == 0 else np.concatenate([prev, arr])
            elif t in _VARINT:
                if u8 is None:
                    u8 = np.frombuffer(buf, np.uint8)
                arr = _cast_varints(varints(u8[a:pos]), t)
                prev = out[f.name]
                out[f.name] = arr if prev.size == 0 else np.concatenate([prev, arr])
        else:
            raise ValueError(f"unsupported wire type {wt} (field {num})")
    for name, values in unpacked.items():
        f = descriptor.fields_by_name[name]
        dt = _FIXED.get(f.type) or _VARINT.get(f.type)
        arr = np.asarray(values, dtype=dt)
        prev = out[name]
        out[name] = arr if prev.size == 0 else np.concatenate([prev, arr])
    return out


def first_uint_field(buf, start: int, end: int, number: int = 1) -> int:
    """The value of varint field `number` if it is the first field (prost writes fields in
    number order, and omits zeros), else 0."""
    if start >= end:
        return 0
    key, pos = read_varint(buf, start)
    if key >> 3 == number and key & 7 == 0:
        return read_varint(buf, pos)[0]
    if key >> 3 > number:
        return 0
    # Not first: scan the whole top level (rare).
    pos = start
    while pos < end:
        key, pos = read_varint(buf, pos)
        wt = key & 7
        if key >> 3 == number and wt == 0:
            return read_varint(buf, pos)[0]
        if wt == 0:
            _, pos = read_varint(buf, pos)
        elif wt == 1:
            pos += 8
        elif wt == 5:
            pos += 4
        elif wt == 2:
            ln, pos = read_varint(buf, pos)
            pos += ln
        else:
            raise ValueError(f"unsupported wire type {wt}")
    return 0
