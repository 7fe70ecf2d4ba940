"""Round trip with the bundled sample (the README's flow): procbaked --insecure-no-auth,
`procbake submit --wait --out`, artifacts byte-identical (sha256) to a local `procbake bake`.
Also the curl-level API: job view, artifact list, ETag/304, schema, metrics, list filter,
cancel of a running bake, preview, status/fetch/cancel CLI commands, SIGTERM exit."""
import hashlib
import json
import os
import subprocess
import time

from common import (Checker, Daemon, files, finish, parse_args, png, request, small_job, submit, tmpdir, wait_state,
                    multipart)

procbaked, procbake, src = parse_args()
c = Checker("roundtrip")
root = tmpdir("pb-roundtrip-")
sample = os.path.join(src, "scripts", "sample", "job.json")


d = Daemon(procbaked, os.path.join(root, "data"), auth=False, args=["--bake-threads", "2"]).start()


def readme_round_trip():
    """The README's submit --wait --out, byte-identical to a local bake; the job's id and folder."""
    # The README's command.
    remote_out = os.path.join(root, "remote")
    r = subprocess.run([procbake, "submit", sample, "--server", d.url, "--wait", "--out", remote_out],
                       capture_output=True, text=True, timeout=180)
    c.check(r.returncode == 0, "submit --wait exit %d: %s %s" % (r.returncode, r.stdout, r.stderr))
    c.check("fetched" in r.stdout and remote_out in r.stdout, "submit prints where the artifacts are: " + r.stdout)
    job_id = r.stdout.split(" as job ")[1].split()[0] if " as job " in r.stdout else ""

    local_out = os.path.join(root, "local")
    r = subprocess.run([procbake, "bake", sample, "--out", local_out, "--threads", "1", "--verify"], capture_output=True,
                       text=True, timeout=180)
    c.check(r.returncode == 0, "local bake: " + r.stderr)
    lf, rf = files(local_out), files(remote_out)
    lf.pop("report.json", None)
    rf_report = rf.pop("report.json", None)
    rf_all = dict(rf)
    # POV-Ray stamps its render date into its renders (verify.png, or verify_w<k>.png per
    # window): compare those by their pixels.
    renders = sorted(k for k in set(lf) | set(rf) if k.startswith("pov/verify") and k.endswith(".png"))
    c.check(renders, "the verify step left no render to compare")
    for name in renders:
        lf.pop(name, None)
        rf.pop(name, None)
        r = subprocess.run([procbake, "compare", os.path.join(local_out, name), os.path.join(remote_out, name),
                            "--tolerance", "0"], capture_output=True, text=True, timeout=60)
        c.check(r.returncode == 0, name + ": verify renders differ: " + r.stdout + r.stderr)
    c.check(len(lf) >= 10, "local bake made %d artifacts" % len(lf))
    c.check(lf == rf, "remote artifacts differ from the local bake: %s" %
            sorted(k for k in set(lf) | set(rf) if lf.get(k) != rf.get(k)))
    c.check(rf_report is not None, "report.json fetched")
    rep = json.load(open(os.path.join(remote_out, "report.json")))
    for a in rep["artifacts"]:
        c.check(rf_all.get(a["name"]) == a["sha256"], "report sha256 of " + a["name"])
    return job_id, remote_out


def api_as_curl(job_id):
    """The job view, artifact list, ETag/304, schema, list filter and metrics."""
    # The API as curl sees it.
    st, h, body = request(d, "GET", "/v1/jobs/" + job_id)
    j = json.loads(body)
    c.check(st == 200 and j["state"] == "succeeded" and j["progress"] == 1.0, "job view: %s" % body[:200])
    c.check(j["plan"]["interpolation"] == "fractal" and j["timings"], "plan and timings in the job view")
    c.check(j["job"]["texture"] == "texture.png" and "/" not in json.dumps(j["job"]), "no server paths in the job")
    st, h, body = request(d, "GET", "/v1/jobs/%s/artifacts" % job_id)
    arts = json.loads(body)["artifacts"]
    names = {a["name"]: a for a in arts}
    c.check(st == 200 and "refined.exr" in names and "report.json" in names, "artifact list: %s" % list(names))
    st, h, body = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % job_id)
    c.check(st == 200 and h.get("content-type") == "image/png", "refined.png content type %s" % h.get("content-type"))
    c.check(h.get("etag") == '"%s"' % names["refined.png"]["sha256"], "ETag is the sha256")
    c.check(hashlib.sha256(body).hexdigest() == names["refined.png"]["sha256"], "served bytes match sha256")
    st, h, body = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % job_id, headers={"If-None-Match": h["etag"]})
    c.check(st == 304 and body == b"", "If-None-Match → 304, got %d" % st)
    st, h, body = request(d, "GET", "/v1/jobs/%s/artifacts/luts/lut_r.exr" % job_id)
    c.check(st == 200 and h.get("content-type") == "image/x-exr", "EXR in a subfolder")
    st, h, body = request(d, "GET", "/v1/jobs/%s/artifacts/report.json" % job_id)
    c.check(st == 200 and h.get("content-type") == "application/json", "report.json served")
    st, h, body = request(d, "GET", "/v1/schema")
    c.check(st == 200 and "properties" in json.loads(body), "schema served")
    st, h, body = request(d, "GET", "/v1/jobs?state=succeeded")
    c.check(st == 200 and any(x["id"] == job_id for x in json.loads(body)["jobs"]), "list filtered by state")
    st, h, body = request(d, "GET", "/v1/jobs?state=done")
    c.check(st == 400 and json.loads(body)["field"] == "state", "bad state filter → 400")
    st, h, body = request(d, "GET", "/metrics")
    text = body.decode()
    for name in ("procbake_queue_depth", 'procbake_jobs{state="succeeded"} 1', "procbake_bake_seconds_bucket",
                 "procbake_artifact_bytes_written_total"):
        c.check(name in text, "metrics has " + name)


def cli_and_cancel(job_id, remote_out):
    """CLI status/fetch; cancel of a running, a queued and a succeeded job."""
    # CLI status / fetch.
    r = subprocess.run([procbake, "status", job_id, "--server", d.url], capture_output=True, text=True, timeout=30)
    c.check(r.returncode == 0 and "succeeded" in r.stdout, "procbake status: " + r.stdout + r.stderr)
    fetched = os.path.join(root, "fetched")
    r = subprocess.run([procbake, "fetch", job_id, "--out", fetched], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ, PROCBAKE_SERVER=d.url))
    c.check(r.returncode == 0 and files(fetched) == files(remote_out), "procbake fetch (server from env): " + r.stderr)

    # Cancel a running bake: it stops at the next row block.
    big = small_job(output={"width": 4096, "height": 4096}, interpolation={"mode": "fractal"},
                    outputs=["refined", "normal", "height"])
    st, h, sub = submit(d, big, {"texture": png(32, 32)})
    c.check(st == 202, "big job accepted: %s" % sub)
    big_id = sub["id"]
    wait_state(d, big_id, states=("running",), timeout=30)
    r = subprocess.run([procbake, "cancel", big_id, "--server", d.url], capture_output=True, text=True, timeout=30)
    c.check(r.returncode == 0, "procbake cancel: " + r.stdout + r.stderr)
    t0 = time.time()
    j = wait_state(d, big_id, timeout=30)
    c.check(j["state"] == "canceled", "running job canceled: " + j["state"])
    c.check(time.time() - t0 < 10, "cancel took %.1f s" % (time.time() - t0))
    st, h, body = request(d, "GET", "/v1/jobs/%s/artifacts" % big_id)
    c.check(st == 409, "no artifacts for a canceled job: %d" % st)
    st, h, body = request(d, "DELETE", "/v1/jobs/%s?keep=true" % job_id)
    c.check(st == 409 and json.loads(body)["field"] == "state", "cancel (keep=true) of a succeeded job → 409")

    # Cancel of a queued job, and --wait exit code 1 for it.
    slow = small_job(output={"width": 3000, "height": 3000}, interpolation={"mode": "fractal"})
    st, h, s1 = submit(d, slow, {"texture": png(16, 16)})
    st, h, s2 = submit(d, small_job(seed=99), {"texture": png(8, 8)})
    st2, _, body = request(d, "DELETE", "/v1/jobs/" + s2["id"])
    c.check(st2 == 200 and json.loads(body)["state"] == "canceled", "queued job canceled at once: %d %s" % (st2, body))
    request(d, "DELETE", "/v1/jobs/" + s1["id"])
    wait_state(d, s1["id"], timeout=30)


def preview_and_refusal():
    """A preview PNG, a preview over its limit, exit code 2 for a refused job."""
    # Preview: a small synchronous bake returning PNG.
    body, ctype = multipart([("job", None, json.dumps(small_job()).encode(), "application/json"),
                             ("texture", "t.png", png(16, 16), "image/png")])
    t0 = time.time()
    st, h, data = request(d, "POST", "/v1/preview", body, {"Content-Type": ctype})
    c.check(st == 200 and h.get("content-type") == "image/png" and data[:8] == b"\x89PNG\r\n\x1a\n",
            "preview PNG: %d %s" % (st, data[:200]))
    c.check(time.time() - t0 < 5, "preview took %.1f s" % (time.time() - t0))
    body, ctype = multipart([("job", None, json.dumps(small_job(output={"scale": 64})).encode(), "application/json"),
                             ("texture", "t.png", png(16, 16), "image/png")])
    st, h, data = request(d, "POST", "/v1/preview", body, {"Content-Type": ctype})
    c.check(st == 413 and json.loads(data)["field"] == "output", "preview over 512² → 413: %d %s" % (st, data[:200]))

    # CLI exit code 2 for a job the server refuses.
    bad = os.path.join(root, "bad.json")
    with open(bad, "w") as f:
        f.write('{"texture": "t.png", "output": {"scale": -1}}')
    with open(os.path.join(root, "t.png"), "wb") as f:
        f.write(png(8, 8))
    r = subprocess.run([procbake, "submit", bad, "--server", d.url, "--wait"], capture_output=True, text=True,
                       timeout=30)
    c.check(r.returncode == 2 and "output.scale" in r.stderr, "bad job → exit 2 naming the field: %d %s" %
            (r.returncode, r.stderr))


try:
    job_id, remote_out = readme_round_trip()
    api_as_curl(job_id)
    cli_and_cancel(job_id, remote_out)
    preview_and_refusal()
finally:
    finish(d, c, root, clean_exit=True)
c.done()
