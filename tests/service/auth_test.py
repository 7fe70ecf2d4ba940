"""Auth matrix: for every /v1 route, no token → 401, wrong token → 401, another tenant's
job id → 404 exactly like an id that does not exist; a tenant lists only its own jobs;
/healthz and /metrics need no token; SIGHUP reloads the token file."""
import json
import os
import signal
import time

from common import (Checker, Daemon, TOKENS, cleanup, multipart, parse_args, png, request, small_job, submit,
                    tmpdir, wait_state)

procbaked, procbake, src = parse_args()
c = Checker("auth")
root = tmpdir("pb-auth-")
d = Daemon(procbaked, os.path.join(root, "data")).start()
alice, bob = TOKENS["alice"], TOKENS["bob"]


def upload_body():
    return multipart([("job", None, json.dumps(small_job()).encode(), "application/json"),
                      ("texture", "t.png", png(8, 8), "image/png")])


try:
    st, _, sub = submit(d, small_job(), token=alice)
    c.check(st == 202, "alice submits: %s" % sub)
    jid = sub["id"]
    wait_state(d, jid, token=alice)

    body, ctype = upload_body()
    routes = [("POST", "/v1/jobs", body, {"Content-Type": ctype}),
              ("POST", "/v1/preview", body, {"Content-Type": ctype}),
              ("GET", "/v1/jobs", None, {}),
              ("GET", "/v1/schema", None, {}),
              ("GET", "/v1/jobs/" + jid, None, {}),
              ("DELETE", "/v1/jobs/" + jid, None, {}),
              ("GET", "/v1/jobs/%s/artifacts" % jid, None, {}),
              ("GET", "/v1/jobs/%s/artifacts/refined.png" % jid, None, {})]
    for method, path, b, h in routes:
        for label, tok in (("no token", None), ("wrong token", "tok-mallory-0123456789abcdef"),
                           ("not bearer", None)):
            hh = dict(h)
            if label == "not bearer":
                hh["Authorization"] = "Basic " + alice
            st, hd, data = request(d, method, path, b, hh, tok)
            p = json.loads(data) if data else {}
            c.check(st == 401 and p.get("field") == "Authorization" and "Bearer" in hd.get("www-authenticate", ""),
                    "%s %s %s: want 401, got %d %s" % (label, method, path, st, data[:200]))
        if jid in path:
            st, hd, data = request(d, method, path, b, h, bob)
            st2, _, data2 = request(d, method, path.replace(jid, "j000000000000000000000000"), b, h, bob)
            p = json.loads(data) if data else {}
            c.check(st == 404 and p.get("field") == "id" and st2 == 404,
                    "other tenant %s %s: want 404, got %d %s" % (method, path, st, data[:200]))
            c.check(data.replace(jid.encode(), b"X") == data2.replace(b"j000000000000000000000000", b"X"),
                    "another tenant's job looks exactly like a missing one (%s %s)" % (method, path))
    st, _, data = request(d, "GET", "/v1/jobs", token=bob)
    c.check(st == 200 and json.loads(data)["jobs"] == [], "bob lists none of alice's jobs")
    st, _, data = request(d, "GET", "/v1/jobs", token=alice)
    c.check(st == 200 and [j["id"] for j in json.loads(data)["jobs"]] == [jid], "alice lists her job")
    st, _, data = request(d, "GET", "/v1/jobs/" + jid, token=alice)
    c.check(st == 200 and json.loads(data)["state"] == "succeeded", "bob's DELETE did nothing to alice's job")
    for path in ("/healthz", "/metrics"):
        st, _, _ = request(d, "GET", path)
        c.check(st == 200, path + " needs no token")
    st, _, data = request(d, "GET", "/metrics")
    c.check(b"alice" not in data and jid.encode() not in data, "metrics name no tenant or job")

    # SIGHUP: a new token file replaces the old one.
    carol = "tok-carol-0123456789abcdef"
    with open(d.tokens_path, "w") as f:
        f.write("%s alice\n%s carol\n" % (alice, carol))
    d.proc.send_signal(signal.SIGHUP)
    deadline = time.time() + 5
    while time.time() < deadline:
        if request(d, "GET", "/v1/jobs", token=carol)[0] == 200:
            break
        time.sleep(0.05)
    c.check(request(d, "GET", "/v1/jobs", token=carol)[0] == 200, "carol's token works after SIGHUP")
    c.check(request(d, "GET", "/v1/jobs", token=bob)[0] == 401, "bob's token is gone after SIGHUP")
    with open(d.tokens_path, "w") as f:
        f.write("short alice\n")
    d.proc.send_signal(signal.SIGHUP)
    time.sleep(0.3)
    c.check(request(d, "GET", "/v1/jobs", token=carol)[0] == 200, "a bad token file keeps the old tokens")
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
