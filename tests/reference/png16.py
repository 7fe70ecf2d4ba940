"""Minimal PNG reader/writer for 8/16-bit grey/RGB(A) files (zlib + struct; numpy for the
array forms), so reference computations in tests depend on nothing of procbake's. Reads
every filter type."""
import struct
import zlib


def read_codes(path):
    """Without numpy: (w, h, channels, rows), rows[y] a list of w·channels integer codes."""
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path + ": not a PNG"
    pos, idat = 8, b""
    while pos < len(data):
        n = struct.unpack(">I", data[pos:pos + 4])[0]
        tag, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        pos += 12 + n
        if tag == b"IHDR":
            w, h, depth, ctype, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert interlace == 0, path + ": interlaced"
        elif tag == b"IDAT":
            idat += body
    ch = {0: 1, 2: 3, 4: 2, 6: 4}[ctype]
    bpp = ch * depth // 8
    raw = zlib.decompress(idat)
    stride = w * bpp
    rows = []
    prev = [0] * stride
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)]
        cur = [0] * stride
        for i in range(stride):
            a = cur[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[i] = (line[i] + p) & 255
        rows.append(cur if depth == 8 else [cur[i] * 256 + cur[i + 1] for i in range(0, stride, 2)])
        prev = cur
    return w, h, ch, rows


def read(path):
    """Returns an array (h, w, channels) of integer codes (uint16 for 16-bit files)."""
    import numpy as np
    w, h, ch, rows = read_codes(path)
    return np.array(rows, dtype=np.int64).reshape(h, w, ch)


def write16(path, img):
    """img: integer array (h, w, channels) of 16-bit codes; writes grey, RGB or RGBA."""
    import numpy as np
    img = np.asarray(img, dtype=np.int64)
    if img.ndim == 2:
        img = img[:, :, None]
    h, w, ch = img.shape
    ctype = {1: 0, 2: 4, 3: 2, 4: 6}[ch]
    be = np.zeros((h, w * ch * 2), dtype=np.uint8)
    flat = img.reshape(h, w * ch)
    be[:, 0::2] = (flat >> 8) & 255
    be[:, 1::2] = flat & 255
    rows = b"".join(b"\x00" + be[y].tobytes() for y in range(h))

    def chunk(tag, body):
        c = struct.pack(">I", len(body)) + tag + body
        return c + struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 16, ctype, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))
