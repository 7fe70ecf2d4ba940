"""Slow bodies cannot stall the daemon (issue 15, D3).

24 clients trickle upload bodies (3 bytes/s, far under min-body-rate) and reconnect when
cut off, for WINDOW seconds, against the default 16 HTTP threads. Meanwhile /healthz is
probed every 50 ms on fresh connections. Guards:
- the body deadline: a trickled body is answered 408 naming min-body-rate (after
  body-grace-seconds, 5 s), not held until max-request-seconds (60 s);
- reserved HTTP threads: uploads take at most http-threads - reserved-http-threads
  threads (12 of 16); the others get 503 + Retry-After before their body is read, so
  /healthz and /metrics keep answering.
The p99 bound is generous (1 s; the target on an idle machine is < 100 ms, and this test
prints the figure) because the machine running it may be loaded; without the reserve,
probes wait seconds for a thread (measured: see docs/reliability.md)."""
import os
import select
import socket
import threading
import time

from common import Checker, Daemon, TOKENS, cleanup, parse_args, request, tmpdir

procbaked, procbake, src = parse_args()
c = Checker("slow_clients")
root = tmpdir("pb-slow-")
tok = TOKENS["alice"]
CLIENTS = 24
WINDOW = 12.0
P99_BOUND = 1.0
d = Daemon(procbaked, os.path.join(root, "data")).start()

HEAD = ("POST /v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer %s\r\n"
        "Content-Type: multipart/form-data; boundary=x\r\nContent-Length: 100000\r\n\r\n" % tok).encode()
lock = threading.Lock()
seen = {}  # status (or "reset") → count
slow_detail = []


def slow_client(stop):
    while time.time() < stop:
        status = "reset"
        try:
            s = socket.create_connection(("127.0.0.1", d.port), timeout=5)
        except OSError:
            time.sleep(0.1)
            continue
        try:
            s.sendall(HEAD + b"--x\r\n")
            while time.time() < stop:
                r, _, _ = select.select([s], [], [], 0.3)
                if r:
                    data = s.recv(65536)
                    if data.startswith(b"HTTP/1.1 "):
                        status = int(data.split(b" ", 2)[1])
                        if status == 408:
                            with lock:
                                slow_detail.append(data)
                    break
                s.send(b"a")
        except OSError:
            pass
        finally:
            s.close()
        with lock:
            seen[status] = seen.get(status, 0) + 1
        if status != 408:
            time.sleep(0.2)


try:
    stop = time.time() + WINDOW
    threads = [threading.Thread(target=slow_client, args=(stop,), daemon=True) for _ in range(CLIENTS)]
    for t in threads:
        t.start()
    time.sleep(1.0)  # let them take every upload slot
    lat, bad = [], 0
    while time.time() < stop - 0.5:
        t0 = time.time()
        try:
            st, _, _ = request(d, "GET", "/healthz", timeout=3)
        except OSError:
            st = None
        lat.append(time.time() - t0)
        bad += st != 200
        time.sleep(0.05)
    try:
        mst, _, metrics = request(d, "GET", "/metrics", timeout=3)
    except OSError:
        mst, metrics = None, b""
    for t in threads:
        t.join(WINDOW + 10)
    lat.sort()
    p50 = lat[len(lat) // 2]
    p99 = lat[min(len(lat) - 1, int(len(lat) * 0.99))]
    print("healthz under %d slow-body clients: %d probes, p50 %.1f ms, p99 %.1f ms, max %.1f ms, %d not 200" %
          (CLIENTS, len(lat), p50 * 1e3, p99 * 1e3, lat[-1] * 1e3, bad))
    print("slow clients' answers: %s" % seen)
    c.check(len(lat) >= 50, "enough probes (%d)" % len(lat))
    c.check(bad == 0, "every /healthz probe answered 200 (%d did not)" % bad)
    c.check(p99 < P99_BOUND, "healthz p99 %.3f s < %.1f s while every upload slot is busy" % (p99, P99_BOUND))
    c.check(mst == 200 and b"procbake_rejected_uploads_busy_total" in metrics, "/metrics answered: %s" % mst)
    c.check(seen.get(503, 0) > 0, "uploads past the slots are refused 503 before their body: %s" % seen)
    c.check(seen.get(408, 0) > 0, "trickled bodies are cut off with 408 within the window: %s" % seen)
    c.check(any(b"min-body-rate" in x for x in slow_detail),
            "the 408 names min-body-rate: %r" % (slow_detail[:1],))
    busy = [l for l in metrics.decode().splitlines() if l.startswith("procbake_rejected_uploads_busy_total ")]
    slow = [l for l in metrics.decode().splitlines() if l.startswith("procbake_rejected_slow_body_total ")]
    c.check(busy and int(busy[0].split()[1]) > 0 and slow and int(slow[0].split()[1]) > 0,
            "metrics count busy and slow refusals: %s %s" % (busy, slow))
    st, _, _ = request(d, "GET", "/healthz", timeout=3)
    c.check(st == 200, "healthy afterwards")
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
