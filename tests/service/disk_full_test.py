"""A full disk is a pause, not a failure (issue 15, D4).

procbaked runs with --data on a small tmpfs (mounted here; needs root: otherwise exit 77,
counted as skipped, with the reason printed). A filler file leaves less room than one job's
outputs above --min-free-bytes, so the first job's artifact writes hit ENOSPC. Expected:
that job goes back to queued (attempt not counted, its partial out/ removed), no job
starts, /healthz says "storage": "low", submits answer 507 problem+json with Retry-After;
after the filler is removed the daemon resumes by itself, every acknowledged job succeeds
with attempts = 1 and its artifacts equal (sha256) those of the same jobs baked by a daemon
with space. Bounded: every wait has a timeout; the tmpfs is unmounted at the end."""
import json
import os
import subprocess
import sys
import time

from common import Checker, Daemon, TOKENS, cleanup, parse_args, png, request, small_job, submit, tmpdir, wait_state

procbaked, procbake, src = parse_args()
if os.geteuid() != 0:
    print("SKIPPED: disk_full needs root to mount a tmpfs (running as uid %d)" % os.geteuid(), flush=True)
    sys.exit(77)
c = Checker("disk_full")
root = tmpdir("pb-diskfull-")
tok = TOKENS["alice"]
tex = png(16, 16)
N = 4
FLOOR = 64 << 10


def job(n):
    return small_job(seed=100 + n, output={"scale": 32}, interpolation={"mode": "fractal"},
                     outputs=["refined", "normal", "height"])


def artifacts(d, jid):
    st, _, body = request(d, "GET", "/v1/jobs/%s/artifacts" % jid, token=tok)
    return {a["name"]: (a["sha256"], a["bytes"]) for a in json.loads(body)["artifacts"] if a["name"] != "report.json"}


def healthz(d):
    st, _, body = request(d, "GET", "/healthz", timeout=5)
    return json.loads(body)


# 1. The same jobs with space: the reference artifacts.
ref = Daemon(procbaked, os.path.join(root, "ref"), args=["--workers", "1", "--bake-threads", "1"])
expected = {}
try:
    ref.start()
    for n in range(N):
        st, _, p = submit(ref, job(n), {"texture": tex}, token=tok)
        c.check(st == 202, "reference submit %d: %s" % (n, st))
        c.check(wait_state(ref, p["id"], token=tok, timeout=60)["state"] == "succeeded", "reference job %d" % n)
        expected[n] = artifacts(ref, p["id"])
finally:
    ref.stop()
job_bytes = min(sum(b for _, b in a.values()) for a in expected.values())
print("one job writes %d bytes of artifacts (report.json aside)" % job_bytes)

mnt = os.path.join(root, "mnt")
os.makedirs(mnt)
r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=%dk" % ((N + 2) * job_bytes // 1024 + 8192), "tmpfs", mnt],
                   capture_output=True, text=True)
if r.returncode != 0:
    print("SKIPPED: cannot mount a tmpfs: " + r.stderr.strip(), flush=True)
    cleanup(root)
    sys.exit(77)
data = os.path.join(mnt, "data")
d = Daemon(procbaked, data, args=["--workers", "1", "--bake-threads", "1", "--min-free-bytes", str(FLOOR)])
d.log_path = os.path.join(root, "procbaked-disk.log")  # not on the full tmpfs
try:
    d.start()
    c.check(healthz(d).get("storage") == "ok", "storage ok at start: %s" % healthz(d))
    # 2. Leave the floor plus a quarter of one job: a job starts, then its writes fail.
    st = os.statvfs(mnt)
    free = st.f_bavail * st.f_frsize
    filler = os.path.join(mnt, "filler")
    with open(filler, "wb") as f:
        left = free - FLOOR - job_bytes // 4
        while left > 0:
            f.write(b"\0" * min(left, 1 << 20))
            left -= 1 << 20
        f.flush()
        os.fsync(f.fileno())
    acked, refused = {}, []
    for n in range(N):
        st, h, p = submit(d, job(n), {"texture": tex}, token=tok, timeout=10)
        if st == 202:
            acked[p["id"]] = n
        else:
            refused.append((st, h, p))
    print("submitted %d: %d acknowledged, refused %s" % (N, len(acked), [r[0] for r in refused]))
    c.check(acked, "at least one job acknowledged before the disk filled")
    for st, h, p in refused:
        c.check(st == 507 and "retry-after" in h and h.get("content-type") == "application/problem+json",
                "a refused submit is 507 problem+json with Retry-After: %s %s" % (st, h))
    def storage_faults():
        st, _, body = request(d, "GET", "/metrics")
        lines = [l for l in body.decode().splitlines() if l.startswith("procbake_storage_faults_total ")]
        return int(lines[0].split()[1]) if lines else -1

    deadline = time.time() + 30  # the first job runs, then its writes fail
    while time.time() < deadline and storage_faults() < 1:
        time.sleep(0.2)
    c.check(storage_faults() >= 1, "metrics: a storage fault counted")
    hz = healthz(d)
    c.check(hz.get("storage") == "low", "/healthz reports storage low: %s" % hz)
    st, h, p = submit(d, job(9), {"texture": tex}, token=tok, timeout=10)
    c.check(st == 507 and h.get("retry-after") and p.get("type", "").endswith("insufficient-storage"),
            "submit while low → 507 insufficient-storage + Retry-After: %s %s %s" % (st, h.get("retry-after"), p))
    st, _, body = request(d, "GET", "/metrics")
    c.check(b"procbake_storage_low 1" in body, "metrics: procbake_storage_low 1")
    time.sleep(2)  # paused: nothing starts, nothing fails
    for jid in acked:
        st, _, body = request(d, "GET", "/v1/jobs/" + jid, token=tok)
        j = json.loads(body)
        c.check(j["state"] == "queued", "job %s waits as queued while the disk is full: %s %s" %
                (jid, j["state"], j.get("error")))
        out = os.path.join(data, "jobs", jid, "out")
        c.check(not os.path.exists(out) or not os.listdir(out), "no partial output of %s left" % jid)
    # 3. Space comes back: the daemon resumes by itself.
    os.remove(filler)
    for jid, n in acked.items():
        j = wait_state(d, jid, token=tok, timeout=120)
        c.check(j["state"] == "succeeded" and j["attempts"] == 1,
                "job %s after space returned: %s, attempts %s, %s" % (jid, j["state"], j["attempts"], j.get("error")))
        if j["state"] == "succeeded":
            got = artifacts(d, jid)
            c.check(got == expected[n], "job %d: artifacts equal the run with space: %s" %
                    (n, sorted(k for k in set(got) | set(expected[n]) if got.get(k) != expected[n].get(k))))
    c.check(healthz(d).get("storage") == "ok", "/healthz storage ok again")
    st, _, _ = submit(d, job(0), {"texture": tex}, token=tok, timeout=10)
    c.check(st == 202, "submits accepted again: %s" % st)
    print("disk_full: %d acknowledged, 0 may fail; %d refused with 507" % (len(acked), len(refused)))
finally:
    d.stop()
    if c.failed:
        print(d.tail(8000))
    subprocess.run(["umount", mnt], capture_output=True)
    cleanup(root)
c.done()
