"""Crash safety: a bounded loop kill -9s the daemon at random moments while clients submit
and workers bake, then restarts it on the same data folder, all with the default
--max-attempts. Afterwards every acknowledged (202) job has succeeded, its artifacts'
sha256 match its report.json and the artifact list, and every artifact equals (sha256)
the same job baked locally by `procbake bake` (exact-precision jobs are deterministic);
no temporary file is left, and every job folder belongs to a stored job."""
import hashlib
import json
import os
import random
import sqlite3
import subprocess
import threading
import time

from common import Checker, Daemon, TOKENS, cleanup, files, parse_args, png, request, small_job, submit, tmpdir, wait_state

procbaked, procbake, src = parse_args()
c = Checker("crash")
root = tmpdir("pb-crash-")
data = os.path.join(root, "data")
tok = TOKENS["alice"]
rng = random.Random(int(os.environ.get("PB_CRASH_SEED", "1234")))
ROUNDS = int(os.environ.get("PB_CRASH_ROUNDS", "6"))
acked = {}  # id → job
tex = png(16, 16)
budget_end = time.time() + 60

d = Daemon(procbaked, data, args=["--workers", "2", "--bake-threads", "1", "--max-queue", "1000",
                                  "--max-jobs-per-tenant", "1000"])  # default --max-attempts (3)
try:
    for rnd in range(ROUNDS):
        if time.time() > budget_end:
            break
        d.start()
        stop = threading.Event()

        def submitter(worker):
            n = 0
            while not stop.is_set() and n < 4:
                n += 1
                job = small_job(seed=rnd * 1000 + worker * 100 + n, output={"scale": 16},
                                interpolation={"mode": "fractal"}, outputs=["refined", "normal", "height"])
                try:
                    st, _, p = submit(d, job, {"texture": tex}, token=tok, timeout=5)
                except OSError:
                    return
                if st == 202:
                    acked[p["id"]] = job

        threads = [threading.Thread(target=submitter, args=(w,)) for w in range(2)]
        for t in threads:
            t.start()
        time.sleep(rng.uniform(0.1, 1.5))
        d.kill9()
        stop.set()
        for t in threads:
            t.join(10)
    c.check(len(acked) >= 5, "acknowledged %d jobs across the crashes" % len(acked))

    # Restart for good: every acknowledged job must finish.
    d.start()
    deadline = time.time() + 120
    compared = 0
    for jid in acked:
        j = wait_state(d, jid, token=tok, timeout=max(1, deadline - time.time()))
        if not c.check(j["state"] == "succeeded", "job %s finished %s: %s" % (jid, j["state"], j.get("error"))):
            continue
        st, _, body = request(d, "GET", "/v1/jobs/%s/artifacts" % jid, token=tok)
        listed = {a["name"]: a["sha256"] for a in json.loads(body)["artifacts"]}
        st, _, rep = request(d, "GET", "/v1/jobs/%s/artifacts/report.json" % jid, token=tok)
        report = json.loads(rep)
        c.check(hashlib.sha256(rep).hexdigest() == listed.get("report.json"), "report.json sha256 of " + jid)
        names = [a["name"] for a in report["artifacts"]]
        c.check({"refined.png", "refined.exr", "normal.png", "height.png"} <= set(names), "artifacts of " + jid)
        for a in report["artifacts"]:
            st, _, blob = request(d, "GET", "/v1/jobs/%s/artifacts/%s" % (jid, a["name"]), token=tok)
            sha = hashlib.sha256(blob).hexdigest()
            c.check(st == 200 and sha == a["sha256"] == listed.get(a["name"]),
                    "%s %s: served sha256 %s, report %s" % (jid, a["name"], sha[:12], a["sha256"][:12]))
        # The same job baked locally, from the same texture: every artifact equal.
        local = os.path.join(root, "local", jid)
        os.makedirs(local)
        with open(os.path.join(local, "t.png"), "wb") as f:
            f.write(tex)
        with open(os.path.join(local, "job.json"), "w") as f:
            json.dump(acked[jid], f)
        r = subprocess.run([procbake, "bake", os.path.join(local, "job.json"), "--out", os.path.join(local, "out"),
                            "--threads", "1"], capture_output=True, text=True, timeout=60)
        if c.check(r.returncode == 0, "local bake of %s: %s" % (jid, r.stderr[-300:])):
            mine = files(os.path.join(local, "out"))
            mine.pop("report.json", None)
            theirs = {k: v for k, v in listed.items() if k != "report.json"}
            c.check(mine == theirs, "%s: artifacts differ from a local bake: %s" %
                    (jid, sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))))
            compared += 1
    rc = d.stop()
    c.check(rc == 0, "clean stop")

    temps = [os.path.join(b, n) for b, _, ns in os.walk(data) for n in ns if n.startswith(".") and ".tmp-" in n]
    c.check(not temps, "no temporary files left: %s" % temps[:5])
    db = sqlite3.connect(os.path.join(data, "jobs.sqlite"))
    ids = {r[0] for r in db.execute("SELECT id FROM jobs")}
    states = dict(db.execute("SELECT state, count(*) FROM jobs GROUP BY state").fetchall())
    c.check(db.execute("PRAGMA integrity_check").fetchone()[0] == "ok", "database intact")
    c.check(db.execute("PRAGMA journal_mode").fetchone()[0] == "wal", "WAL mode")
    db.close()
    c.check(set(acked) <= ids, "every acknowledged job is stored")
    c.check(set(states) <= {"succeeded"}, "every stored job succeeded: %s" % states)
    folders = set(os.listdir(os.path.join(data, "jobs")))
    c.check(folders <= ids, "no job folder without a job: %s" % sorted(folders - ids)[:5])
    c.check(compared == len(acked), "every acknowledged job compared with a local bake: %d of %d" %
            (compared, len(acked)))
    print("crash: %d rounds, %d acknowledged jobs, %d stored, %d equal to a local bake" %
          (ROUNDS, len(acked), len(ids), compared))
finally:
    if d.proc:
        d.kill9()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
