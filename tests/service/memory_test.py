"""Memory comes back (issue 15, D1).

Five 50 MB job parts (a JSON array of 3.8 million short strings under an unknown key,
inside the 64 MiB upload cap) are submitted one after another to a daemon at the default 16 HTTP
threads; each is refused 422 after parsing. Then, idle, the daemon's resident memory
(VmRSS from /proc) must be within 300 MB of its idle figure before the submits. Without
returning freed memory to the system each HTTP thread's malloc arena kept ~560 MB
(issue 15 measured 130 MB -> 2.9 GB after five; this array: +190 MB per submit)."""
import os
import time

from common import Checker, Daemon, TOKENS, cleanup, multipart, parse_args, png, request, small_job, submit, tmpdir

procbaked, procbake, src = parse_args()
c = Checker("memory")
root = tmpdir("pb-mem-")
tok = TOKENS["alice"]
BOUND_KB = 300 * 1024


def proc_kb(pid, key):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return -1


d = Daemon(procbaked, os.path.join(root, "data")).start()
try:
    # Warm up every code path once (a small job end to end), then take the idle figure.
    st, _, p = submit(d, small_job(), token=tok)
    c.check(st == 202, "a small job is accepted: %s" % st)
    time.sleep(1.0)
    idle = proc_kb(d.proc.pid, "VmRSS")
    n = 50 * 1000 * 1000 // 13
    text = ('{"texture": "t.png", "output": {"scale": 4}, "seed": 3, "pad": [' +
            ",".join(['"abcdefghij"'] * n) + "]}").encode()
    body, ctype = multipart([("job", "job.json", text, "application/json"), ("texture", "t.png", png(8, 8), "image/png")])
    print("job part: %.1f MB" % (len(text) / 1e6))
    for i in range(5):
        st, _, data = request(d, "POST", "/v1/jobs", body, {"Content-Type": ctype}, tok, timeout=120)
        c.check(st == 422 and b'"field":"pad"' in data,
                "50 MB job with an unknown key: want 422 field pad, got %s %s" % (st, data[:200]))
        print("after submit %d: VmRSS %d MB" % (i + 1, proc_kb(d.proc.pid, "VmRSS") >> 10), flush=True)
    time.sleep(2.0)
    after = proc_kb(d.proc.pid, "VmRSS")
    peak = proc_kb(d.proc.pid, "VmHWM")
    print("idle %d MB, after five 50 MB submits and 2 s idle %d MB (peak %d MB)" % (idle >> 10, after >> 10, peak >> 10))
    c.check(after - idle < BOUND_KB, "RSS after idle within 300 MB of the idle figure: %d -> %d MB" %
            (idle >> 10, after >> 10))
    st, _, _ = request(d, "GET", "/healthz", timeout=3)
    c.check(st == 200, "healthy afterwards")
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
