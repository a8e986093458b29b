"""Write the swatches package's data (``features.npy`` and ``images/<id>.png``) for ``n`` items.

Kept as a script so the repository holds no binary files; the tests and the
worked example in docs/own-robot.md run it before installing the package.
"""

from __future__ import annotations

import struct
import sys
import zlib
from pathlib import Path

import numpy as np


def png(rgb: tuple[int, int, int], size: int = 32) -> bytes:
    """A one-colour PNG (8-bit RGB), written with zlib alone."""
    row = b"\0" + bytes(rgb) * size
    raw = zlib.compress(row * size)

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", size, size, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", raw) + chunk(b"IEND", b"")


def main(package: Path, n: int) -> None:
    rng = np.random.default_rng(0)
    colours = rng.integers(0, 256, size=(n, 3))
    images = package / "images"
    images.mkdir(parents=True, exist_ok=True)
    for i, colour in enumerate(colours):
        (images / f"{i}.png").write_bytes(png(tuple(int(c) for c in colour)))
    # Features: the colour, centred and scaled into the unit ball.
    features = (colours / 255.0 - 0.5) / np.sqrt(3 * 0.25)
    np.save(package / "features.npy", features)


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]))
