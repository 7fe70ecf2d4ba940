"""procbaked with --backend slurm on a real single-node Slurm (scripts/slurm/start-local.sh).

1. The bundled sample through Slurm (4 tiles): every artifact equal (sha256) to a local
   `procbake bake`, the same artifact list in report.json.
2. A tile task killed mid-tile (SIGKILL to its procbake while its tile is absent): the
   tile is submitted again and the job still succeeds with identical output.
3. Cancel: DELETE removes the job's Slurm tasks and its shared folder.
4. kill -9 of the daemon during a Slurm job: the restarted daemon adopts the running
   array job by name (no new submission) and finishes with identical output.
Exit 77 (CTest skip) when Slurm cannot start here, with start-local.sh's reason.
argv: PROCBAKED PROCBAKE SOURCE_DIR"""
import hashlib
import json
import os
import signal
import subprocess
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "service"))
from common import Checker, Daemon, cleanup, files, parse_args, request, submit, tmpdir, wait_state  # noqa: E402

procbaked, procbake, src = parse_args()

env_dir = os.environ.get("PROCBAKE_SLURM_DIR", "/tmp/procbake-slurm")
os.environ["SLURM_CONF"] = os.path.join(env_dir, "slurm.conf")
r = subprocess.run([os.path.join(src, "scripts", "slurm", "start-local.sh")], capture_output=True, text=True,
                   timeout=120)
if r.returncode == 77:
    print("SKIP: " + r.stderr.strip())
    sys.exit(77)
if r.returncode != 0:
    print("FAIL: start-local.sh exit %d: %s %s" % (r.returncode, r.stdout, r.stderr))
    sys.exit(1)
print(r.stdout.strip())

c = Checker("slurm")
root = tmpdir("pb-slurm-")
shared = os.path.join(root, "shared")
sample_dir = os.path.join(src, "scripts", "sample")
with open(os.path.join(sample_dir, "job.json"), "rb") as f:
    sample_job = f.read()
images = {}
for part in ("texture", "heightfield"):
    name = json.loads(sample_job).get(part)
    if name is None:
        continue
    with open(os.path.join(sample_dir, name), "rb") as f:
        images[part] = f.read()


def squeue(job_id):
    r = subprocess.run(["squeue", "--noheader", "--array", "--name=procbake-" + job_id, "--format=%F %K %T"],
                       capture_output=True, text=True, timeout=30)
    return [line.split() for line in r.stdout.splitlines() if line.strip()]


def fetch_all(d, job_id, out):
    st, _, data = request(d, "GET", "/v1/jobs/%s/artifacts" % job_id)
    c.check(st == 200, "artifact list %d" % st)
    for a in json.loads(data).get("artifacts", []):
        st, _, body = request(d, "GET", "/v1/jobs/%s/artifacts/%s" % (job_id, a["name"]))
        p = os.path.join(out, a["name"])
        os.makedirs(os.path.dirname(p), exist_ok=True)
        with open(p, "wb") as f:
            f.write(body)
        c.check(hashlib.sha256(body).hexdigest() == a["sha256"], "artifact %s sha256 as listed" % a["name"])


def same_as_local(out, what):
    lf, rf = files(local_out), files(out)
    lf.pop("report.json", None)
    rf.pop("report.json", None)
    c.check(len(lf) >= 10, "local bake made %d artifacts" % len(lf))
    c.check(sorted(lf) == sorted(rf), "%s: same artifact names (%s)" % (what, sorted(set(lf) ^ set(rf))))
    diff = [n for n in lf if rf.get(n) != lf[n]]
    c.check(not diff, "%s: artifacts differ from the local bake: %s" % (what, diff))
    with open(os.path.join(local_out, "report.json")) as f:
        lr = json.load(f)
    with open(os.path.join(out, "report.json")) as f:
        rr = json.load(f)
    c.check(lr["artifacts"] == rr["artifacts"], "%s: report.json lists the same artifacts" % what)
    c.check(rr.get("cluster", {}).get("backend") == "slurm", "%s: report.json has the cluster section" % what)
    return rr


def submit_sample():
    st, _, body = submit(d, sample_job, images)
    c.check(st == 202, "submit %d %s" % (st, body))
    return body["id"]


def wait_running_task(job_id, timeout=60):
    deadline = time.time() + timeout
    while time.time() < deadline:
        running = [t for t in squeue(job_id) if t[2] == "RUNNING"]
        if running:
            return running
        time.sleep(0.1)
    return []


def tile_processes(job_id):
    """pid → tile index of the bake-tile processes of this job."""
    out = {}
    job_dir = os.path.join(shared, "jobs", job_id)
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open("/proc/%s/cmdline" % pid, "rb") as f:
                argv = f.read().split(b"\0")
        except OSError:
            continue
        if b"bake-tile" in argv and job_dir.encode() in argv and b"--tile" in argv:
            out[int(pid)] = int(argv[argv.index(b"--tile") + 1])
    return out


local_out = os.path.join(root, "local")
r = subprocess.run([procbake, "bake", os.path.join(sample_dir, "job.json"), "--out", local_out, "--threads", "2"],
                   capture_output=True, text=True, timeout=180)
c.check(r.returncode == 0, "local bake: " + r.stderr)

common_args = ["--backend", "slurm", "--shared", shared, "--slurm-max-tasks", "2", "--slurm-poll-ms", "250",
               "--slurm-mem", "500", "--slurm-time-limit", "10", "--no-verify", "--bake-threads", "2"]
data = os.path.join(root, "data")
d = Daemon(procbaked, data, auth=False, args=common_args + ["--tile-size", "256"]).start()
try:
    # 1. The sample, 2×2 tiles of 256.
    t0 = time.time()
    jid = submit_sample()
    j = wait_state(d, jid, timeout=120)
    c.check(j["state"] == "succeeded", "sample through slurm: %s" % j)
    out1 = os.path.join(root, "out1")
    fetch_all(d, jid, out1)
    rep = same_as_local(out1, "sample")
    c.check(rep["cluster"]["grid"]["tiles"] == 4, "4 tiles: %s" % rep["cluster"]["grid"])
    c.check(not os.path.exists(os.path.join(shared, "jobs", jid)), "shared folder removed after success")
    print("sample, 4 tiles, K=2: %.1f s" % (time.time() - t0))
finally:
    d.stop()

# 2.–4. with 4×4 tiles of 128, so tasks are still running when we act.
d = Daemon(procbaked, data, auth=False, args=common_args + ["--tile-size", "128"]).start()
try:
    # 2. Kill one task's process mid-tile.
    t0 = time.time()
    jid = submit_sample()
    killed = None
    deadline = time.time() + 60
    while time.time() < deadline and killed is None:
        for pid, tile in tile_processes(jid).items():
            sidecar = os.path.join(shared, "jobs", jid, "tiles", "%d.json" % tile)
            if not os.path.exists(sidecar):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    continue
                time.sleep(0.2)
                # Mid-tile only if the tile did not land just before the signal.
                if not os.path.exists(sidecar):
                    killed = tile
                    break
        time.sleep(0.05)
    c.check(killed is not None, "found a bake-tile process to kill")
    j = wait_state(d, jid, timeout=150)
    c.check(j["state"] == "succeeded", "job with a killed task: %s" % j)
    out2 = os.path.join(root, "out2")
    fetch_all(d, jid, out2)
    rep = same_as_local(out2, "killed task")
    c.check(rep["cluster"]["tiles_resubmitted"] >= 1 and rep["cluster"]["submissions"] >= 2,
            "the killed tile %s was submitted again: %s" % (killed, rep["cluster"]))
    c.check("lost" in d.tail(200000), "daemon log names the lost tile")
    print("killed tile %s, 16 tiles, K=2: %.1f s" % (killed, time.time() - t0))

    # 3. Cancel while tasks run.
    jid = submit_sample()
    c.check(bool(wait_running_task(jid)), "cancel: a task is running")
    st, _, body = request(d, "DELETE", "/v1/jobs/" + jid)
    c.check(st in (200, 202), "DELETE %d %s" % (st, body))
    j = wait_state(d, jid, states=("canceled", "failed", "succeeded"), timeout=60)
    c.check(j["state"] == "canceled", "canceled: %s" % j["state"])
    deadline = time.time() + 20
    while time.time() < deadline and squeue(jid):
        time.sleep(0.2)
    c.check(squeue(jid) == [], "no slurm tasks left after cancel: %s" % squeue(jid))
    c.check(not tile_processes(jid), "no bake-tile process left after cancel")
    c.check(not os.path.exists(os.path.join(shared, "jobs", jid)), "shared folder removed after cancel")

    # 4. kill -9 the daemon mid-job; the restart adopts the array job by name.
    t0 = time.time()
    jid = submit_sample()
    c.check(bool(wait_running_task(jid)), "restart: a task is running")
    before = squeue(jid)
    array_ids = {t[0] for t in before}
    d.kill9()
    time.sleep(1)
    c.check(bool(squeue(jid)), "tasks keep running while the daemon is down")
    d.start()
    j = wait_state(d, jid, timeout=150)
    c.check(j["state"] == "succeeded", "job across a daemon restart: %s" % j)
    out4 = os.path.join(root, "out4")
    fetch_all(d, jid, out4)
    rep = same_as_local(out4, "daemon restart")
    c.check(rep["cluster"]["submissions"] == 0, "restart adopted the array job %s instead of submitting: %s"
            % (sorted(array_ids), rep["cluster"]))
    c.check("adopted slurm job" in d.tail(200000), "daemon log says it adopted the job")
    print("daemon kill -9 + restart, 16 tiles: %.1f s" % (time.time() - t0))
finally:
    d.stop()
    c.check(not [p for p in os.listdir("/proc") if p.isdigit() and tile_processes("")], "no stray bake-tile")

# 5. Tasks that always fail: after slurm-tile-attempts submissions the job fails, naming the tile.
d = Daemon(procbaked, os.path.join(root, "data5"), auth=False,
           args=common_args + ["--tile-size", "256", "--slurm-procbake", "/bin/false", "--slurm-tile-attempts", "2"]).start()
try:
    t0 = time.time()
    jid = submit_sample()
    j = wait_state(d, jid, timeout=90)
    err = json.dumps(j.get("error"))
    c.check(j["state"] == "failed" and "tile" in err and "2 times" in err, "failing tasks fail the job: %s" % j)
    c.check("/tmp" not in err and shared not in err, "the error names no server path: " + err)
    c.check(squeue(jid) == [], "no tasks left after the failure")
    print("failing tasks -> job failed after 2 submissions: %.1f s" % (time.time() - t0))
finally:
    d.stop()

cleanup(root)
c.done()
