"""Auth matrix: for every /v1 route, no token → 401, wrong token → 401, another tenant's
job id → 404 exactly like an id that does not exist; a tenant lists only its own jobs;
/healthz and /metrics need no token; SIGHUP reloads the token file."""
import json
import os
import signal
import socket
import time

from common import (Checker, Daemon, TOKENS, finish, multipart, parse_args, png, request, small_job, submit,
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

    # A chunked upload without a token is answered 401 and its connection closed: the
    # unread body must never be parsed as a request of its own (request smuggling).
    for path in ("/v1/jobs", "/v1/preview"):
        s = socket.create_connection(("127.0.0.1", d.port), timeout=10)
        try:
            s.sendall(("POST %s HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=x\r\n"
                       "Transfer-Encoding: chunked\r\n\r\n" % path).encode())
            got = b""
            t0 = time.time()
            while b"\r\n\r\n" not in got and time.time() - t0 < 5:
                chunk = s.recv(65536)
                if not chunk:
                    break
                got += chunk
            smuggled = ("GET /v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer %s\r\n\r\n" % alice).encode()
            try:
                s.sendall(smuggled)
            except OSError:
                pass
            closed = False
            while time.time() - t0 < 8:
                try:
                    chunk = s.recv(65536)
                except (socket.timeout, ConnectionResetError):
                    closed = True
                    break
                if not chunk:
                    closed = True
                    break
                got += chunk
            c.check(got.startswith(b"HTTP/1.1 401"), "chunked %s without a token → 401: %r" % (path, got[:200]))
            c.check(got.count(b"HTTP/1.1 ") == 1 and b"HTTP/1.1 200" not in got,
                    "chunked %s: the bytes after the refused request got no answer: %r" % (path, got[:600]))
            # The daemon shuts the connection down right after the 401; the bound is generous
            # (the 5 s read timeout would otherwise be what ends it, the loop gives up at 8 s).
            c.check(closed and time.time() - t0 < 4.5,
                    "chunked %s: the connection is closed after the 401 (%.2f s)" % (path, time.time() - t0))
        finally:
            s.close()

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
    finish(d, c, root)
c.done()
