"""The pixel size of a PNG or JPEG photo, read from its header without decoding the image.

A few bytes of header decide how much memory a decoder allocates: a 2 MB PNG can claim
25000 x 25000 pixels (1.9 GB decoded in colour). Reading the size first lets an import refuse
such a file before any decoder sees it. PNG keeps it in its first chunk (IHDR); JPEG in its
frame header (SOFn), after the segments (EXIF, ICC profiles) that come before it.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import BinaryIO

# the most pixels an import decodes a photo to by default: a 50 MP camera's (150 MB in colour)
MAX_PIXELS = 50_000_000
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
JPEG_START = b"\xff\xd8"
# JPEG markers without a length (TEM, RSTn) and the frame headers that carry the size (SOFn:
# 0xC0..0xCF but DHT 0xC4, JPG 0xC8 and DAC 0xCC)
JPEG_STANDALONE = {0x01, *range(0xD0, 0xD8)}
JPEG_FRAME = set(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
JPEG_END, JPEG_SCAN = 0xD9, 0xDA


def photo_size(path: str | Path) -> tuple[int, int] | None:
    """(width, height) in pixels of the PNG or JPEG file ``path``, from its header; None when
    it is neither, or its header is truncated or damaged. Raises OSError when it cannot be read."""
    with open(path, "rb") as stream:
        start = stream.read(len(PNG_SIGNATURE))
        if start == PNG_SIGNATURE:
            return _png_size(stream)
        if start.startswith(JPEG_START):
            stream.seek(len(JPEG_START))
            return _jpeg_size(stream)
    return None


def _png_size(stream: BinaryIO) -> tuple[int, int] | None:
    chunk = stream.read(16)  # length, "IHDR", width, height
    if len(chunk) < 16 or chunk[4:8] != b"IHDR":
        return None
    width, height = struct.unpack(">II", chunk[8:])
    return (width, height) if width and height else None


def _jpeg_size(stream: BinaryIO) -> tuple[int, int] | None:
    while stream.read(1) == b"\xff":
        marker = stream.read(1)
        while marker == b"\xff":  # fill bytes before a marker
            marker = stream.read(1)
        if not marker or marker[0] in (JPEG_END, JPEG_SCAN):
            return None  # no frame header before the image data
        if marker[0] in JPEG_STANDALONE:
            continue
        field = stream.read(2)
        if len(field) < 2 or (length := struct.unpack(">H", field)[0]) < 2:
            return None
        if marker[0] in JPEG_FRAME:
            frame = stream.read(5)  # precision, height, width
            if len(frame) < 5:
                return None
            height, width = struct.unpack(">HH", frame[1:])
            return (width, height) if width and height else None
        stream.seek(length - 2, 1)
    return None
