"""Overload: a burst above the queue depth gets 503 + Retry-After while /healthz answers
quickly; the per-tenant limit answers 429 + Retry-After (set through --config); idle and
slow connections cannot hold the HTTP threads past the read timeout."""
import json
import os
import socket
import threading
import time

from common import Checker, Daemon, TOKENS, cleanup, parse_args, png, request, small_job, submit, tmpdir

procbaked, procbake, src = parse_args()
c = Checker("overload")
root = tmpdir("pb-overload-")
tok = TOKENS["alice"]
slow = small_job(output={"width": 2048, "height": 2048}, interpolation={"mode": "fractal"})
tex = png(16, 16)


def healthz_ms(d):
    t0 = time.time()
    st, _, _ = request(d, "GET", "/healthz", timeout=5)
    return st, (time.time() - t0) * 1000


d = Daemon(procbaked, os.path.join(root, "data"), args=["--max-queue", "4", "--workers", "1", "--bake-threads", "1",
                                                        "--http-threads", "8", "--read-timeout", "1",
                                                        "--retry-after", "7"]).start()
try:
    results, health = [], []
    stop = threading.Event()

    def burst(i):
        results.append(submit(d, dict(slow, seed=i), {"texture": tex}, token=tok, timeout=30))

    def probe():
        while not stop.is_set():
            health.append(healthz_ms(d))
            time.sleep(0.02)

    p = threading.Thread(target=probe)
    p.start()
    threads = [threading.Thread(target=burst, args=(i,)) for i in range(20)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    stop.set()
    p.join(10)
    accepted = [r for r in results if r[0] == 202]
    rejected = [r for r in results if r[0] == 503]
    c.check(len(accepted) + len(rejected) == 20, "every submit got 202 or 503: %s" % sorted(r[0] for r in results))
    c.check(1 <= len(accepted) <= 6, "accepted %d (queue depth 4, 1 worker)" % len(accepted))
    c.check(len(rejected) >= 14, "rejected %d with 503" % len(rejected))
    c.check(all(r[1].get("retry-after") == "7" for r in rejected), "every 503 has Retry-After: 7")
    c.check(all(r[2].get("field") == "queue" and "max-queue" in r[2].get("detail", "") for r in rejected),
            "503 problem names the queue and its limit")
    worst = max(ms for _, ms in health) if health else 1e9
    c.check(health and all(st == 200 for st, _ in health), "healthz always 200 (%d probes)" % len(health))
    c.check(worst < 500, "healthz worst %.0f ms during the burst" % worst)
    st, _, data = request(d, "GET", "/metrics")
    c.check(b"procbake_rejected_queue_full_total" in data and b"procbake_queue_depth" in data, "metrics count it")

    # Idle connections (more than the HTTP threads) are dropped after the read timeout.
    idle = [socket.create_connection(("127.0.0.1", d.port)) for _ in range(12)]
    for s in idle[:6]:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")  # headers never finished
    time.sleep(0.1)
    st, ms = healthz_ms(d)
    c.check(st == 200 and ms < 3000, "healthz answers past 12 idle connections in %.0f ms" % ms)
    for s in idle:
        s.close()

    for r in accepted:
        request(d, "DELETE", "/v1/jobs/" + r[2]["id"], token=tok)
finally:
    d.stop()
    if c.failed:
        print(d.tail())

# Slow headers: clients trickling one header line per second (each read within the read
# timeout) outnumber the HTTP threads; the head deadline cuts them off so /healthz answers.
d = Daemon(procbaked, os.path.join(root, "data3"), args=["--http-threads", "4", "--read-timeout", "5",
                                                        "--header-timeout", "2"]).start()
try:
    stop_trickle = threading.Event()
    slow_socks = [socket.create_connection(("127.0.0.1", d.port)) for _ in range(8)]
    cut_off = []

    def trickle(s):
        try:
            s.sendall(b"GET /healthz HTTP/1.1\r\n")
            while not stop_trickle.is_set():
                s.sendall(b"X-Slow: 1\r\n")
                time.sleep(1.0)
                s.settimeout(0.01)
                try:
                    if s.recv(1) == b"":
                        cut_off.append(s)
                        return
                except socket.timeout:
                    pass
                finally:
                    s.settimeout(None)
        except OSError:
            cut_off.append(s)

    threads = [threading.Thread(target=trickle, args=(s,), daemon=True) for s in slow_socks]
    for t in threads:
        t.start()
    time.sleep(0.5)
    t0 = time.time()
    st, _, _ = request(d, "GET", "/healthz", timeout=10)
    waited = time.time() - t0
    c.check(st == 200 and waited < 5, "healthz past 8 slow-header clients on 4 threads: %s after %.1f s" % (st, waited))
    deadline = time.time() + 6
    while len(cut_off) < len(slow_socks) and time.time() < deadline:
        time.sleep(0.2)
    c.check(len(cut_off) == len(slow_socks), "slow-header connections cut off: %d of %d" % (len(cut_off), len(slow_socks)))
    stop_trickle.set()
    for s in slow_socks:
        s.close()
    # A normal client with keep-alive is not cut off between its requests inside the deadline.
    st, _, _ = request(d, "GET", "/healthz")
    c.check(st == 200, "normal request after the slow clients")
finally:
    d.stop()
    if c.failed:
        print(d.tail())

# Per-tenant limit, through a config file (the command line would override it).
conf = os.path.join(root, "procbaked.conf")
with open(conf, "w") as f:
    f.write("# overload test\nmax-queue = 100\nmax-jobs-per-tenant = 2\nworkers = 1\nbake-threads = 1\n")
d = Daemon(procbaked, os.path.join(root, "data2"), args=["--config", conf]).start()
try:
    got = [submit(d, dict(slow, seed=i), {"texture": tex}, token=tok) for i in range(3)]
    c.check([g[0] for g in got] == [202, 202, 429], "tenant limit: %s" % [g[0] for g in got])
    c.check(got[2][1].get("retry-after") is not None and got[2][2].get("field") == "tenant", "429 has Retry-After")
    st, _, p = submit(d, dict(slow, seed=9), {"texture": tex}, token=TOKENS["bob"])
    c.check(st == 202, "another tenant is not limited by alice's jobs")
    for g in got[:2] + [(st, None, p)]:
        request(d, "DELETE", "/v1/jobs/" + g[2]["id"], token=TOKENS["bob"] if g[2] is p else tok)
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
