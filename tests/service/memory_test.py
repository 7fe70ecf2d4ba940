"""Memory comes back, and a large job part is never parsed (issue 15, D1 and item 4).

Five 50 MB job parts (a JSON array of 3.8 million short strings under an unknown key,
inside the 64 MiB upload cap) are submitted one after another to a daemon at the default
16 HTTP threads, twice:
1. default options: the part is over max-job-bytes (1 MiB) and is refused 413 naming `job`
   before it is parsed; the peak (VmHWM) stays within 300 MB of idle (the body and its
   split part: ~100 MB) and RSS after idle within 300 MB of the idle figure;
2. --max-job-bytes 64 MiB: each part is parsed and refused 422 (field pad); RSS after idle
   within 300 MB of idle (without returning freed memory each HTTP thread's malloc arena
   kept ~560 MB: issue 15 measured 130 MB -> 2.9 GB after five), the parse peak under 700 MB
   above idle (issue 15 measured ~1 GB per submit; 0.35 GB here)."""
import os
import time

from common import Checker, Daemon, TOKENS, cleanup, multipart, parse_args, png, request, small_job, submit, tmpdir

procbaked, procbake, src = parse_args()
c = Checker("memory")
root = tmpdir("pb-mem-")
tok = TOKENS["alice"]
MB = 1024  # kB


def proc_kb(pid, key):
    with open("/proc/%d/status" % pid) as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return -1


n = 50 * 1000 * 1000 // 13
text = ('{"texture": "t.png", "output": {"scale": 4}, "seed": 3, "pad": [' +
        ",".join(['"abcdefghij"'] * n) + "]}").encode()
body, ctype = multipart([("job", "job.json", text, "application/json"), ("texture", "t.png", png(8, 8), "image/png")])
print("job part: %.1f MB" % (len(text) / 1e6))


def run(name, args, want_status, want_field, peak_bound_kb):
    d = Daemon(procbaked, os.path.join(root, name), args=args).start()
    try:
        # Warm up every code path once (a small job end to end), then take the idle figure.
        st, _, p = submit(d, small_job(), token=tok)
        c.check(st == 202, "a small job is accepted: %s" % st)
        time.sleep(1.0)
        idle = proc_kb(d.proc.pid, "VmRSS")
        for i in range(5):
            st, _, data = request(d, "POST", "/v1/jobs", body, {"Content-Type": ctype}, tok, timeout=120)
            c.check(st == want_status and ('"field":"%s"' % want_field).encode() in data,
                    "%s: 50 MB job part: want %d field %s, got %s %s" % (name, want_status, want_field, st, data[:200]))
            print("%s: after submit %d: VmRSS %d MB" % (name, i + 1, proc_kb(d.proc.pid, "VmRSS") >> 10), flush=True)
        time.sleep(2.0)
        after = proc_kb(d.proc.pid, "VmRSS")
        peak = proc_kb(d.proc.pid, "VmHWM")
        print("%s: idle %d MB, after five 50 MB submits and 2 s idle %d MB, peak %d MB (+%d MB)" %
              (name, idle >> 10, after >> 10, peak >> 10, (peak - idle) >> 10))
        c.check(after - idle < 300 * MB, "%s: RSS after idle within 300 MB of the idle figure: %d -> %d MB" %
                (name, idle >> 10, after >> 10))
        c.check(peak - idle < peak_bound_kb, "%s: peak within %d MB of idle: %d -> %d MB" %
                (name, peak_bound_kb >> 10, idle >> 10, peak >> 10))
        st, _, _ = request(d, "GET", "/healthz", timeout=3)
        c.check(st == 200, "healthy afterwards")
    finally:
        d.stop()
        if c.failed:
            print(d.tail())


try:
    run("default", [], 413, "job", 300 * MB)
    run("parsed", ["--max-job-bytes", str(64 << 20)], 422, "pad", 700 * MB)
finally:
    cleanup(root)
c.done()
