"""Deleting and retention (issue 15, item 5), on a real daemon and its SQLite file.

DELETE of a finished job answers 204 and removes its row, artifacts and inputs (GET → 404,
the folder gone); another tenant's DELETE answers 404 and removes nothing; ?keep=true
never removes (409 on a finished job); an active job is canceled (200/202) and kept, a
second DELETE removes it; `procbake delete ID` does the same from the CLI. --retain-days:
finished_at is moved 3 days back in the SQLite file of the stopped daemon (a clock we can
move, no sleep) and the sweep at start removes exactly that job. --max-tenant-bytes: once
the tenant's durable artifact bytes reach the quota, submits answer 507 (over-quota), and
deleting a job makes room again."""
import json
import os
import sqlite3
import subprocess

from common import Checker, Daemon, TOKENS, cleanup, parse_args, png, request, small_job, submit, tmpdir, wait_state

procbaked, procbake, src = parse_args()
c = Checker("retention")
root = tmpdir("pb-retention-")
data = os.path.join(root, "data")
alice, bob = TOKENS["alice"], TOKENS["bob"]


def done_job(d, seed, tok=alice):
    st, _, p = submit(d, small_job(seed=seed), {"texture": png(8, 8)}, token=tok)
    c.check(st == 202, "submit %d: %s" % (seed, st))
    j = wait_state(d, p["id"], token=tok, timeout=60)
    c.check(j["state"] == "succeeded", "job %s succeeded: %s" % (p["id"], j["state"]))
    return p["id"]


def job_bytes(d, jid, tok=alice):
    st, _, body = request(d, "GET", "/v1/jobs/%s/artifacts" % jid, token=tok)
    return sum(a["bytes"] for a in json.loads(body)["artifacts"])


d = Daemon(procbaked, data, args=["--workers", "1", "--bake-threads", "1", "--retain-days", "2"])
try:
    d.start()
    a = done_job(d, 1)
    folder = os.path.join(data, "jobs", a)
    c.check(os.path.isdir(os.path.join(folder, "input")) and os.path.isdir(os.path.join(folder, "out")),
            "the job folder holds input/ and out/")
    # Range is ignored: httplib 0.11.4 sent a Content-Length near 2^64 for a range past the end.
    st, h, whole = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % a, token=alice)
    st2, h2, part = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % a, token=alice,
                            headers={"Range": "bytes=99999999-"})
    c.check(st2 == 200 and part == whole and int(h2.get("content-length", -1)) == len(whole),
            "Range past the end: the whole artifact with 200: %s %s" % (st2, h2.get("content-length")))
    st, _, body = request(d, "DELETE", "/v1/jobs/" + a, token=bob)
    c.check(st == 404, "another tenant's DELETE → 404: %d" % st)
    st, _, body = request(d, "DELETE", "/v1/jobs/%s?keep=true" % a, token=alice)
    c.check(st == 409, "DELETE ?keep=true of a finished job → 409: %d" % st)
    st, _, body = request(d, "DELETE", "/v1/jobs/%s?keep=maybe" % a, token=alice)
    c.check(st == 400 and json.loads(body)["field"] == "keep", "keep=maybe → 400 naming keep: %d" % st)
    c.check(os.path.isdir(folder), "nothing removed by the refused DELETEs")
    st, _, body = request(d, "DELETE", "/v1/jobs/" + a, token=alice)
    c.check(st == 204 and body == b"", "DELETE of a finished job → 204: %d %s" % (st, body[:100]))
    c.check(not os.path.exists(folder), "its folder (artifacts and inputs) is gone")
    st, _, _ = request(d, "GET", "/v1/jobs/" + a, token=alice)
    c.check(st == 404, "GET after DELETE → 404: %d" % st)
    st, _, _ = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % a, token=alice)
    c.check(st == 404, "artifact after DELETE → 404: %d" % st)
    st, _, _ = request(d, "DELETE", "/v1/jobs/" + a, token=alice)
    c.check(st == 404, "a second DELETE → 404: %d" % st)

    # An active job: canceled and kept, then removed by a second DELETE.
    slow = small_job(output={"width": 3000, "height": 3000}, interpolation={"mode": "fractal"})
    st, _, p = submit(d, slow, {"texture": png(16, 16)}, token=alice)
    wait_state(d, p["id"], token=alice, states=("running",), timeout=30)
    st, _, body = request(d, "DELETE", "/v1/jobs/" + p["id"], token=alice)
    c.check(st == 202 and json.loads(body)["cancel_requested"], "DELETE of a running job → 202 cancel: %d" % st)
    j = wait_state(d, p["id"], token=alice, timeout=30)
    c.check(j["state"] == "canceled", "the running job stopped as canceled: %s" % j["state"])
    r = subprocess.run([procbake, "delete", p["id"], "--server", d.url, "--token", alice], capture_output=True,
                       text=True, timeout=30)
    c.check(r.returncode == 0 and "deleted" in r.stdout, "procbake delete: %s %s" % (r.stdout, r.stderr))
    st, _, _ = request(d, "GET", "/v1/jobs/" + p["id"], token=alice)
    c.check(st == 404, "the canceled job is gone after procbake delete: %d" % st)
    r = subprocess.run([procbake, "delete", p["id"], "--server", d.url, "--token", alice], capture_output=True,
                       text=True, timeout=30)
    c.check(r.returncode != 0 and "404" in r.stdout + r.stderr, "procbake delete of a gone job fails: %s %s" %
            (r.stdout, r.stderr))

    # Retention: two finished jobs; one is moved 3 days into the past while the daemon is stopped.
    old, young = done_job(d, 2), done_job(d, 3)
    d.stop()
    db = sqlite3.connect(os.path.join(data, "jobs.sqlite"))
    db.execute("UPDATE jobs SET finished_at = finished_at - 3 * 86400 WHERE id = ?", (old,))
    db.commit()
    db.close()
    d.start()
    st_old, _, _ = request(d, "GET", "/v1/jobs/" + old, token=alice)
    st_young, _, _ = request(d, "GET", "/v1/jobs/" + young, token=alice)
    c.check(st_old == 404 and not os.path.exists(os.path.join(data, "jobs", old)),
            "a job finished 3 days ago is removed at start with --retain-days 2: %d" % st_old)
    c.check(st_young == 200 and os.path.isdir(os.path.join(data, "jobs", young)), "a fresh job is kept: %d" % st_young)
    per_job = job_bytes(d, young)
    d.stop()

    # Quota: used ≥ quota refuses; one job (per_job bytes) fits under per_job + 1, two do not.
    d.args += ["--max-tenant-bytes", str(per_job + 1)]
    d.start()
    b = done_job(d, 4)
    st, h, body = submit(d, small_job(seed=5), {"texture": png(8, 8)}, token=alice)
    c.check(st == 507 and body.get("type", "").endswith("over-quota") and body.get("field") == "tenant",
            "over max-tenant-bytes → 507 over-quota: %s %s" % (st, body))
    st, _, _ = submit(d, small_job(seed=5), {"texture": png(8, 8)}, token=bob)
    c.check(st == 202, "another tenant is not affected: %s" % st)
    st, _, _ = request(d, "DELETE", "/v1/jobs/" + b, token=alice)
    st, _, _ = submit(d, small_job(seed=5), {"texture": png(8, 8)}, token=alice)
    c.check(st == 202, "after a DELETE the tenant may submit again: %s" % st)
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
