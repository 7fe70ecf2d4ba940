"""Image bombs cost little (issue 15, D2).

1. 16 concurrent submits of a 69-byte PNG whose header claims 8000x8000 (inside
   max-image-pixels) against a default daemon: each is answered 422 naming the truncation,
   and the daemon's peak resident memory (VmHWM from /proc) stays under 1 GB. Without the
   streamed PNG check each would allocate the whole 8000x8000 image (about 1 GB as floats)
   before finding the data missing.
2. With --max-decode-pixels 1000000: an image larger than the whole budget is refused 413
   naming max-decode-pixels; six concurrent 700x700 uploads all succeed, and the daemon's
   own high-water mark of decoded pixels in flight (procbake_decode_pixels) never exceeds
   the budget (a work count, not a timing)."""
import os
import struct
import threading
import time
import zlib

from common import (Checker, Daemon, TOKENS, cleanup, parse_args, png_header_only, request, small_job, submit,
                    tmpdir)

procbaked, procbake, src = parse_args()
c = Checker("decode_budget")
root = tmpdir("pb-bomb-")
tok = TOKENS["alice"]
RSS_BOUND_KB = 1 << 20  # 1 GB


def proc_kb(pid, key):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return -1


def solid_png(w, h):
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    row = b"\x00" + bytes((90, 120, 200)) * w
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(row * h, 6)) +
            chunk(b"IEND", b""))


def concurrently(n, fn):
    out = [None] * n

    def run(i):
        t0 = time.time()
        try:
            out[i] = fn(i) + (time.time() - t0,)
        except OSError as e:
            out[i] = (None, {}, str(e), time.time() - t0)
    ts = [threading.Thread(target=run, args=(i,)) for i in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(120)
    return out


def metric(d, name):
    st, _, m = request(d, "GET", "/metrics", timeout=5)
    for line in m.decode().splitlines():
        if line.startswith(name + " "):
            return int(line.split()[1])
    return None


d = Daemon(procbaked, os.path.join(root, "data")).start()
d2 = None
try:
    bomb = png_header_only(8000, 8000)
    print("header-only PNG: %d bytes" % len(bomb))
    job = small_job(output={"scale": 1})
    before = proc_kb(d.proc.pid, "VmHWM")
    res = concurrently(16, lambda i: submit(d, job, {"texture": bomb}, token=tok, timeout=60))
    peak = proc_kb(d.proc.pid, "VmHWM")
    slowest = max(r[3] for r in res)
    print("16 concurrent 8000x8000 header-only PNGs: VmHWM %d -> %d MB, slowest answer %.3f s" %
          (before >> 10, peak >> 10, slowest))
    for st, hd, p, dt in res:
        ok = st == 422 and isinstance(p, dict) and p.get("field") == "texture" and "truncated" in p.get("detail", "")
        c.check(ok, "header-only 8000x8000 PNG: want 422 texture naming the truncation, got %s %s" % (st, p))
    c.check(peak < RSS_BOUND_KB, "peak RSS %d MB < 1024 MB" % (peak >> 10))
    c.check(slowest < 3, "every bomb answered quickly (slowest %.3f s; the target is 1 s, 3 s allows for load)" % slowest)
    # A complete image of the same kind still works (the check does not refuse good PNGs).
    st, _, p = submit(d, small_job(output={"scale": 1}), {"texture": solid_png(300, 200)}, token=tok)
    c.check(st == 202, "a complete 300x200 PNG is accepted: %s %s" % (st, p))
    d.stop()

    d2 = Daemon(procbaked, os.path.join(root, "data2"), args=["--max-decode-pixels", "1000000"]).start()
    st, _, p = submit(d2, small_job(output={"scale": 1}), {"texture": solid_png(1001, 1000)}, token=tok)
    c.check(st == 413 and p.get("field") == "texture" and "max-decode-pixels" in p.get("detail", ""),
            "an image over the whole decode budget: want 413 naming max-decode-pixels, got %s %s" % (st, p))
    img = solid_png(700, 700)
    res = concurrently(6, lambda i: submit(d2, small_job(output={"scale": 1}, seed=i), {"texture": img}, token=tok,
                                           timeout=60))
    statuses = [r[0] for r in res]
    c.check(all(s == 202 for s in statuses), "six 700x700 uploads under a 1M-pixel budget all accepted: %s" %
            [(r[0], r[2]) for r in res if r[0] != 202][:2])
    hw = None
    st, _, m = request(d2, "GET", "/metrics", timeout=5)
    for line in m.decode().splitlines():
        if line.startswith('procbake_decode_pixels{of="high_water"}'):
            hw = int(line.split()[1])
    print("decode high-water mark with a 1000000-pixel budget: %s pixels" % hw)
    c.check(hw is not None and 490000 <= hw <= 1000000, "decoded pixels in flight never over the budget: %s" % hw)
finally:
    d.stop()
    if d2:
        d2.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
