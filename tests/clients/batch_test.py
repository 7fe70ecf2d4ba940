"""`procbake batch` end to end: a 20-asset manifest baked twice (the second run bakes
nothing and is timed), corrupted / deleted / edited outputs rebaked and nothing else,
outputs identical to `procbake bake`, a failing asset, a bad manifest, Ctrl-C, and (with
PROCBAKED given) the same manifest through a real procbaked on 127.0.0.1.
usage: batch_test.py PROCBAKE [PROCBAKED]"""
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tinypng  # noqa: E402

failures = []
passed = 0


def check(cond, what):
    global passed
    if cond:
        passed += 1
    else:
        failures.append(what)
        print("FAIL", what, flush=True)


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def tree(folder):
    """{relative path: (sha256, mtime_ns)} of every file under folder."""
    out = {}
    for root, _, files in os.walk(folder):
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = (sha256(p), os.stat(p).st_mtime_ns)
    return out


TEMPLATE = {
    "texture": "tex/t00.png",
    "colorspace": "srgb",
    "output": {"scale": 2},
    "interpolation": {"mode": "fractal", "r_min": 0.1, "octaves": 2, "H": 0.9, "scale": 1.0},
    "materials": [{"match": "#3050a0", "function": "water", "coef": 0.4},
                  {"match": "#c0a870", "function": "sand", "coef": 0.5}],
    "blend": {"mode": "nonuniform"},
    "lut": {"size": 32}, "period": 4,
    "outputs": ["refined", "luts", "height", "normal"],
}


def write_inputs(root, n=20):
    os.makedirs(os.path.join(root, "tex"), exist_ok=True)
    for i in range(n):
        def px(x, y, i=i):
            # Water / sand regions whose border moves with i.
            return (48, 80, 160) if x + (y * (i % 5)) // 4 < 6 + i % 7 else (192, 168, 112)
        tinypng.write(os.path.join(root, "tex", "t%02d.png" % i), 16, 16, px)
    assets = []
    for i in range(n):
        over = {"texture": "tex/t%02d.png" % i, "seed": i, "output": {"scale": 2 + i % 3}}
        assets.append({"name": "asset_%02d" % i, "overrides": over})
    manifest = {"version": 1, "template": TEMPLATE, "assets": assets}
    path = os.path.join(root, "manifest.json")
    with open(path, "w") as f:
        json.dump(manifest, f, indent=1)
    return path, manifest


def run(cmd, timeout=120, **kw):
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    return r, time.monotonic() - t0


def summary_of(out):
    with open(os.path.join(out, "batch-summary.json")) as f:
        return json.load(f)


def local_first_and_second_run(exe, manifest_path, manifest, out):
    """First run: everything bakes. Second run: nothing to do, nothing touched."""
    r, t1 = run([exe, "batch", manifest_path, "--local", "--out", out, "--jobs", "2"])
    check(r.returncode == 0, "first run exit %d: %s %s" % (r.returncode, r.stdout[-2000:], r.stderr[-2000:]))
    s = summary_of(out)
    check(s["counts"]["baked"] == 20 and s["counts"]["skipped"] == 0, "first run counts %s" % s["counts"])
    check(s["ok"] is True and s["exit_code"] == 0, "first run summary ok/exit_code")
    check("asset_00" in r.stdout and "20 assets: 20 baked" in r.stdout, "summary table on stdout")
    for a in manifest["assets"]:
        d = os.path.join(out, a["name"])
        check(os.path.isfile(os.path.join(d, "refined.exr")), a["name"] + ": refined.exr")
        check(os.path.isfile(os.path.join(d, "batch_stamp.json")), a["name"] + ": stamp")
    check(not [f for f in os.listdir(out) if f.startswith(".")], "no partial folders left")
    before = tree(out)
    del before["batch-summary.json"]

    r, t2 = run([exe, "batch", manifest_path, "--local", "--out", out, "--jobs", "2"])
    check(r.returncode == 0, "second run exit %d: %s" % (r.returncode, r.stderr[-2000:]))
    s = summary_of(out)
    check(s["counts"]["skipped"] == 20 and s["counts"]["baked"] == 0, "second run counts %s" % s["counts"])
    after = tree(out)
    del after["batch-summary.json"]
    check(before == after, "second run changed files")
    print("batch: first run %.2f s (20 baked), second run %.2f s (20 skipped, verified by sha256)" % (t1, t2))
    check(t2 < t1, "second run (%.2f s) should be faster than the first (%.2f s)" % (t2, t1))


def local_same_bytes_as_bake(exe, tmp, out):
    """Same bytes as `procbake bake` of the same job."""
    job = dict(TEMPLATE, texture=os.path.join(tmp, "tex", "t07.png"), seed=7, output={"scale": 2 + 7 % 3})
    with open(os.path.join(tmp, "job07.json"), "w") as f:
        json.dump(job, f)
    direct = os.path.join(tmp, "direct07")
    rb, _ = run([exe, "bake", os.path.join(tmp, "job07.json"), "--out", direct, "--threads", "1"])
    check(rb.returncode == 0, "direct bake: " + rb.stderr)
    with open(os.path.join(direct, "report.json")) as f:
        want = {a["name"]: a["sha256"] for a in json.load(f)["artifacts"]}
    with open(os.path.join(out, "asset_07", "report.json")) as f:
        got = {a["name"]: a["sha256"] for a in json.load(f)["artifacts"]}
    check(want == got, "batch artifacts differ from procbake bake of the same job")


def local_repair_run(exe, manifest_path, manifest, out):
    """Damage: a flipped byte, a deleted file, an edited override; only those rebake.
    Edits the manifest (asset_15's seed) in memory and on disk."""
    p3 = os.path.join(out, "asset_03", "refined.png")
    good3 = sha256(p3)
    with open(p3, "r+b") as f:
        f.seek(100)
        b = f.read(1)
        f.seek(100)
        f.write(bytes([b[0] ^ 0xff]))
    os.remove(os.path.join(out, "asset_11", "luts", "lut_r.png"))
    manifest["assets"][15]["overrides"]["seed"] = 99
    with open(manifest_path, "w") as f:
        json.dump(manifest, f)
    r, t3 = run([exe, "batch", manifest_path, "--local", "--out", out, "--jobs", "2"])
    check(r.returncode == 0, "repair run exit %d: %s" % (r.returncode, r.stderr[-2000:]))
    s = summary_of(out)
    baked = sorted(a["name"] for a in s["assets"] if a["state"] == "baked")
    check(baked == ["asset_03", "asset_11", "asset_15"], "repair run baked %s" % baked)
    reasons = {a["name"]: a.get("reason", "") for a in s["assets"] if a["state"] == "baked"}
    check("refined.png sha256 mismatch" in reasons.get("asset_03", ""), "reason 03: %s" % reasons)
    check("lut_r.png missing" in reasons.get("asset_11", ""), "reason 11: %s" % reasons)
    check("changed" in reasons.get("asset_15", ""), "reason 15: %s" % reasons)
    check(sha256(p3) == good3, "rebaked refined.png is bit-identical to the first bake")
    print("batch: repair run %.2f s (3 rebaked: corrupted byte, deleted LUT, edited seed)" % t3)


def local_failing_asset(exe, tmp, manifest):
    """A missing texture fails one asset (exit 1), the rest succeed."""
    bad = dict(manifest)
    bad["assets"] = manifest["assets"][:3] + [{"name": "broken", "overrides": {"texture": "tex/nope.png"}}]
    bad_path = os.path.join(tmp, "bad_manifest.json")
    with open(bad_path, "w") as f:
        json.dump(bad, f)
    out2 = os.path.join(tmp, "out2")
    r, _ = run([exe, "batch", bad_path, "--local", "--out", out2])
    check(r.returncode == 1, "failing asset: exit %d, want 1" % r.returncode)
    s = summary_of(out2)
    check(s["counts"]["failed"] == 1 and s["counts"]["baked"] == 3, "failing asset counts %s" % s["counts"])
    err = [a.get("error", "") for a in s["assets"] if a["name"] == "broken"][0]
    check("texture" in err, "failing asset names the field: %r" % err)
    check(not os.path.exists(os.path.join(out2, "broken")), "failed asset leaves no folder")


def local_bad_manifest(exe, tmp):
    """A bad manifest: exit 2, every bad asset named, nothing baked; no mode: usage error."""
    worse = {"template": TEMPLATE, "assets": [
        {"name": "a", "overrides": {"materials": [{"function": "water", "coef": 1.5}]}},
        {"name": "a"},
        {"name": "../x"},
        {"name": "b", "overides": {}}]}
    worse_path = os.path.join(tmp, "worse.json")
    with open(worse_path, "w") as f:
        json.dump(worse, f)
    out3 = os.path.join(tmp, "out3")
    r, _ = run([exe, "batch", worse_path, "--local", "--out", out3])
    check(r.returncode == 2, "bad manifest exit %d" % r.returncode)
    for want in ("assets[0] (a): materials[0].coef 1.5: must be in [0, 1]", "assets[1] (a).name: duplicate",
                 'assets[2].name "../x"', "assets[3].overides: unknown key"):
        check(want in r.stderr, "bad manifest message lacks %r: %r" % (want, r.stderr))
    check(not os.path.exists(os.path.join(out3, "a")), "bad manifest bakes nothing")
    r, _ = run([exe, "batch", worse_path, "--out", out3])
    check(r.returncode == 2 and "--local" in r.stderr, "missing mode: usage error")


def local_ctrl_c(exe, tmp):
    """Ctrl-C: running bakes stop, exit 130, no half-written asset folder."""
    # Each bake must outlast the 0.5 s before Ctrl-C by far, however fast the engine gets:
    # 2048² at 16 samples per pixel.
    big = {"template": dict(TEMPLATE, output={"width": 2048, "height": 2048, "samples": 16}),
           "assets": [{"name": "big_%d" % i, "overrides": {"seed": i}} for i in range(6)]}
    big_path = os.path.join(tmp, "big.json")
    with open(big_path, "w") as f:
        json.dump(big, f)
    out4 = os.path.join(tmp, "out4")
    p = subprocess.Popen([exe, "batch", big_path, "--local", "--out", out4, "--jobs", "2"], cwd=tmp,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stderr.readline()  # "batch: 6 assets ...": the workers are starting
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    try:
        so, se = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        p.kill()
        so, se = p.communicate()
    check(p.returncode == 130, "Ctrl-C exit %s, want 130: %s" % (p.returncode, se[-1000:]))
    s = summary_of(out4)
    check(s["counts"]["canceled"] >= 4, "Ctrl-C counts %s" % s["counts"])
    left = [f for f in os.listdir(out4) if f.startswith(".")]
    check(not left, "Ctrl-C left partial folders %s" % left)
    for a in s["assets"]:
        if a["state"] != "baked":
            check(not os.path.exists(os.path.join(out4, a["name"])), a["name"] + ": canceled asset has a folder")


def local_tests(exe, tmp):
    """Every local-mode case, in order (the repair run edits the manifest the later cases
    and the server tests use). Returns the manifest's path."""
    manifest_path, manifest = write_inputs(tmp)
    out = os.path.join(tmp, "out")
    local_first_and_second_run(exe, manifest_path, manifest, out)
    local_same_bytes_as_bake(exe, tmp, out)
    local_repair_run(exe, manifest_path, manifest, out)
    local_failing_asset(exe, tmp, manifest)
    local_bad_manifest(exe, tmp)
    local_ctrl_c(exe, tmp)
    return manifest_path


def server_tests(exe, procbaked, tmp, manifest_path):
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "service"))
    import common  # the service tests' daemon helper
    data = os.path.join(tmp, "data")
    os.makedirs(data)
    d = common.Daemon(procbaked, data, auth=True, args=["--workers", "2"]).start()
    token = common.TOKENS["alice"]
    try:
        out = os.path.join(tmp, "srv")
        r, t1 = run([exe, "batch", manifest_path, "--server", d.url, "--token", token, "--out", out, "--jobs", "4"])
        check(r.returncode == 0, "server batch exit %d: %s %s" % (r.returncode, r.stdout[-1500:], r.stderr[-1500:]))
        s = summary_of(out)
        check(s["counts"]["baked"] == 20, "server batch counts %s" % s["counts"])
        check(all(a.get("job_id") for a in s["assets"]), "server batch records job ids")
        st, _, hz = common.request(d, "GET", "/healthz")
        version = json.loads(hz).get("version")
        with open(os.path.join(out, s["assets"][0]["name"], "batch_stamp.json")) as f:
            stamped = json.load(f).get("engine_version")
        check(version and stamped == version, "stamp engine_version %r, /healthz version %r" % (stamped, version))
        # Same bytes as the local bake of the same manifest.
        same = True
        for a in s["assets"]:
            with open(os.path.join(out, a["name"], "report.json")) as f:
                srv = {x["name"]: x["sha256"] for x in json.load(f)["artifacts"]}
            with open(os.path.join(tmp, "out", a["name"], "report.json")) as f:
                loc = {x["name"]: x["sha256"] for x in json.load(f)["artifacts"]}
            same &= srv == loc
        check(same, "server artifacts differ from the local batch")
        r, t2 = run([exe, "batch", manifest_path, "--server", d.url, "--token", token, "--out", out])
        s = summary_of(out)
        check(r.returncode == 0 and s["counts"]["skipped"] == 20, "server re-run counts %s" % s["counts"])
        print("batch --server: first run %.2f s (20 baked), second run %.2f s (20 skipped)" % (t1, t2))
        r, _ = run([exe, "batch", manifest_path, "--server", d.url, "--token", "wrong", "--out", out, "--force"])
        check(r.returncode != 0 and "401" in r.stdout + r.stderr, "wrong token fails with 401: %s" % r.stderr[-500:])

        # Ctrl-C cancels the running jobs on the server.
        with open(manifest_path) as f:
            m = json.load(f)
        m["template"]["output"] = {"width": 2048, "height": 2048, "samples": 16}
        m["assets"] = [{"name": a["name"], "overrides": {"seed": a["overrides"]["seed"]}} for a in m["assets"][:4]]
        slow = os.path.join(tmp, "slow.json")
        with open(slow, "w") as f:
            json.dump(m, f)
        out5 = os.path.join(tmp, "srv5")
        p = subprocess.Popen([exe, "batch", slow, "--server", d.url, "--token", token, "--out", out5, "--jobs", "4"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        p.stderr.readline()
        time.sleep(1.5)
        p.send_signal(signal.SIGINT)
        try:
            so, se = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            so, se = p.communicate()
        check(p.returncode == 130, "server Ctrl-C exit %s: %s %s" % (p.returncode, so[-800:], se[-800:]))
        s = summary_of(out5)
        ids = [a["job_id"] for a in s["assets"] if a.get("job_id") and a["state"] == "canceled"]
        check(len(ids) >= 1, "server Ctrl-C canceled jobs %s" % s["counts"])
        for jid in ids:
            st = common.wait_state(d, jid, token=token, timeout=30)["state"]
            check(st == "canceled", "job %s after Ctrl-C: %s" % (jid, st))
    finally:
        d.stop()


def fake_server_tests(exe, tmp):
    """Server mode against a scripted fake daemon: a job that failed under the content key
    is not replayed forever (a fresh key, one more try), --force always uses a fresh key,
    and the engine version the daemon reports at /healthz goes into the stamp."""
    import http.server
    import threading
    report = json.dumps({"artifacts": []}).encode()
    keys = []
    jobs = {}  # Idempotency-Key -> job id

    class H(http.server.BaseHTTPRequestHandler):
        def answer(self, status, obj, ctype="application/json"):
            body = obj if isinstance(obj, bytes) else json.dumps(obj).encode()
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def do_POST(self):
            self.rfile.read(int(self.headers.get("Content-Length", "0")))
            key = self.headers.get("Idempotency-Key", "")
            keys.append(key)
            # A key of the content alone ("batch-" + 40 hex) names an old job that failed.
            jid = jobs.setdefault(key, ("jfail%d" if key.count("-") == 1 else "jok%d") % len(jobs))
            self.answer(202, {"id": jid, "state": "queued"})

        def do_GET(self):
            if self.path == "/healthz":
                return self.answer(200, {"status": "ok", "version": "9.9.9-fake"})
            parts = self.path.split("/")  # "", v1, jobs, ID[, artifacts[, NAME]]
            if len(parts) < 4 or not parts[3].startswith("j"):
                return self.answer(404, {"status": 404, "detail": "job not found", "field": "id"})
            jid = parts[3]
            if len(parts) == 4:
                if jid.startswith("jfail"):
                    return self.answer(200, {"id": jid, "state": "failed", "progress": 0,
                                             "error": {"kind": "io", "field": "", "message": "old failure"}})
                return self.answer(200, {"id": jid, "state": "succeeded", "progress": 1})
            if len(parts) == 5:
                return self.answer(200, {"id": jid, "artifacts": [
                    {"name": "report.json", "bytes": len(report), "sha256": hashlib.sha256(report).hexdigest()}]})
            return self.answer(200, report)

        def log_message(self, *a):
            pass

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), H)
    url = "http://127.0.0.1:%d" % httpd.server_address[1]
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        m = {"version": 1, "template": TEMPLATE, "assets": [{"name": "one", "overrides": {"seed": 1}}]}
        path = os.path.join(tmp, "fake_manifest.json")
        with open(path, "w") as f:
            json.dump(m, f)
        out = os.path.join(tmp, "fake_out")
        r, _ = run([exe, "batch", path, "--server", url, "--out", out], cwd=tmp, timeout=60)
        check(r.returncode == 0, "fake server batch exit %d: %s" % (r.returncode, r.stderr[-800:]))
        check(len(keys) == 2 and keys[1].startswith(keys[0] + "-"),
              "a failed job's key is replaced by a fresh one, once: %s" % keys)
        stamp = {}
        try:
            with open(os.path.join(out, "one", "batch_stamp.json")) as f:
                stamp = json.load(f)
        except (OSError, ValueError):
            pass
        check(stamp.get("engine_version") == "9.9.9-fake",
              "the daemon's /healthz version is the stamp's: %s" % stamp.get("engine_version"))
        first = list(keys)
        del keys[:]
        r, _ = run([exe, "batch", path, "--server", url, "--out", out, "--force"], cwd=tmp, timeout=60)
        check(r.returncode == 0, "fake server --force exit %d: %s" % (r.returncode, r.stderr[-800:]))
        check(len(keys) == 1 and keys[0] not in first and keys[0].startswith(first[0] + "-"),
              "--force submits under a fresh key: %s (before: %s)" % (keys, first))
    finally:
        httpd.shutdown()
        httpd.server_close()


def main():
    exe = os.path.abspath(sys.argv[1])
    procbaked = os.path.abspath(sys.argv[2]) if len(sys.argv) > 2 else None
    tmp = tempfile.mkdtemp(prefix="procbake-batch-")
    try:
        manifest_path = local_tests(exe, tmp)
        fake_server_tests(exe, tmp)
        if procbaked:
            server_tests(exe, procbaked, tmp, manifest_path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print("batch_test: %d checks passed, %d failed" % (passed, len(failures)))
    sys.exit(1 if failures else 0)


if __name__ == "__main__":
    main()
