"""Tiny 8-bit RGB PNGs written with zlib + struct, for test inputs."""
import struct
import zlib


def encode(w, h, pixel):
    """pixel(x, y) -> (r, g, b) in 0..255; row 0 is the top row."""
    def chunk(tag, data):
        c = struct.pack(">I", len(data)) + tag + data
        return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    rows = b"".join(b"\x00" + b"".join(bytes(pixel(x, y)) for x in range(w)) for y in range(h))
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


def write(path, w, h, pixel):
    with open(path, "wb") as f:
        f.write(encode(w, h, pixel))
