"""Serialized FMU state without pickle: a checked header and raw little-endian arrays.

Layout::

    b"ISCSTATE" | u32 header length | JSON header | array bytes ... | sha256 of all before

The header names the model and the geometry digest, and lists each array's name, dtype
(only float64, int64, bool and uint8 are accepted), shape and byte range. Decoding checks the
magic, the checksum, the model, the digest and every size before it builds an array, so a
corrupted or foreign blob is refused with a message and nothing in it is ever executed.
"""
from __future__ import annotations

import hashlib
import json
import struct

import numpy as np

MAGIC = b"ISCSTATE"
VERSION = 1
_DTYPES = {"<f8": np.float64, "<i8": np.int64, "|b1": np.bool_, "|u1": np.uint8}


class StateBlobError(ValueError):
    """A state blob that is not a valid state of this FMU."""


def encode(model: str, digest: str, arrays: dict[str, np.ndarray]) -> bytes:
    entries, chunks, offset = [], [], 0
    for name, value in arrays.items():
        a = np.asarray(value)  # tobytes() writes C order; ascontiguousarray would make 0-d 1-d
        if a.dtype == np.uint8:  # raw bytes, e.g. an FMU state inside a checkpoint
            pass
        elif a.dtype.kind == "f":
            a = a.astype("<f8", copy=False)
        elif a.dtype.kind in "iu":
            a = a.astype("<i8", copy=False)
        elif a.dtype.kind == "b":
            a = a.astype("|b1", copy=False)
        else:
            raise StateBlobError(f"state array {name!r} has unsupported dtype {a.dtype}")
        raw = a.tobytes()
        entries.append({"name": name, "dtype": a.dtype.str, "shape": list(a.shape),
                        "offset": offset, "nbytes": len(raw)})
        chunks.append(raw)
        offset += len(raw)
    header = json.dumps({"version": VERSION, "model": model, "digest": digest,
                         "arrays": entries}).encode()
    body = MAGIC + struct.pack("<I", len(header)) + header + b"".join(chunks)
    return body + hashlib.sha256(body).digest()


def decode(blob: bytes, model: str, digest: str) -> dict[str, np.ndarray]:
    blob = bytes(blob)
    if len(blob) < len(MAGIC) + 4 + 32 or not blob.startswith(MAGIC):
        raise StateBlobError("not a serialized state of this FMU (bad magic)")
    body, checksum = blob[:-32], blob[-32:]
    if hashlib.sha256(body).digest() != checksum:
        raise StateBlobError("serialized state is corrupted (checksum mismatch)")
    (hlen,) = struct.unpack_from("<I", body, len(MAGIC))
    start = len(MAGIC) + 4
    try:
        header = json.loads(body[start:start + hlen])
    except (ValueError, UnicodeDecodeError):
        raise StateBlobError("serialized state has an unreadable header") from None
    if not isinstance(header, dict) or header.get("version") != VERSION:
        raise StateBlobError("serialized state has an unsupported version")
    if header.get("model") != model:
        raise StateBlobError(f"serialized state belongs to model {header.get('model')!r}, "
                             f"not {model!r}")
    if header.get("digest") != digest:
        raise StateBlobError("serialized state was made for a different geometry file")
    data = body[start + hlen:]
    arrays = {}
    for e in header.get("arrays", []):
        try:
            name, dtype, shape = str(e["name"]), _DTYPES[e["dtype"]], tuple(int(s) for s in e["shape"])
            offset, nbytes = int(e["offset"]), int(e["nbytes"])
        except (KeyError, TypeError, ValueError):
            raise StateBlobError("serialized state has a malformed array entry") from None
        count = int(np.prod(shape)) if shape else 1
        if min(shape, default=0) < 0 or nbytes != count * np.dtype(dtype).itemsize \
                or offset < 0 or offset + nbytes > len(data):
            raise StateBlobError(f"serialized state array {name!r} has inconsistent sizes")
        arrays[name] = np.frombuffer(data, dtype=dtype, count=count, offset=offset).reshape(shape).copy()
    return arrays
