"""Tiny 8-bit RGB PNGs for test inputs (the writer is tests/service/common.py's png)."""
import os
import sys


# The one PNG writer of the Python tests is tests/service/common.py's png(w, h, pixel).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "service"))
from common import png as encode  # noqa: E402


def write(path, w, h, pixel):
    with open(path, "wb") as f:
        f.write(encode(w, h, pixel))
