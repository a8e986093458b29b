"""JSON-safe encodings of arrays and random generators.

State dicts must survive a round trip through JSON text (a database column)
and continue bit-identically, so arrays are stored as base64 of their raw
little-endian bytes and the 128-bit PCG64 integers as decimal strings
(JSON numbers would lose precision in most readers).
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np
from numpy.typing import NDArray


def pack_array(a: NDArray[Any]) -> dict[str, Any]:
    arr = np.ascontiguousarray(a)
    dtype = arr.dtype.newbyteorder("<")
    return {
        "dtype": dtype.str,
        "shape": list(arr.shape),
        "data": base64.b64encode(arr.astype(dtype, copy=False).tobytes()).decode("ascii"),
    }


def unpack_array(d: dict[str, Any]) -> NDArray[Any]:
    try:
        raw = base64.b64decode(d["data"])
        arr = np.frombuffer(raw, dtype=np.dtype(d["dtype"])).reshape(d["shape"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"corrupt array in state dict: {exc}") from None
    return arr.astype(arr.dtype.newbyteorder("="), copy=True)


def pack_rng(rng: np.random.Generator) -> dict[str, Any]:
    state = rng.bit_generator.state
    if state["bit_generator"] != "PCG64":
        raise ValueError(f"unsupported bit generator {state['bit_generator']}")
    return {
        "bit_generator": "PCG64",
        "state": str(state["state"]["state"]),
        "inc": str(state["state"]["inc"]),
        "has_uint32": int(state["has_uint32"]),
        "uinteger": int(state["uinteger"]),
    }


def unpack_rng(d: dict[str, Any]) -> np.random.Generator:
    try:
        if d["bit_generator"] != "PCG64":
            raise ValueError(f"unsupported bit generator {d['bit_generator']!r}")
        bit_generator = np.random.PCG64()
        bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": int(d["state"]), "inc": int(d["inc"])},
            "has_uint32": int(d["has_uint32"]),
            "uinteger": int(d["uinteger"]),
        }
    except (KeyError, TypeError) as exc:
        raise ValueError(f"corrupt random-generator state: {exc}") from None
    return np.random.Generator(bit_generator)
