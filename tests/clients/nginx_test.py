"""procbaked behind Debian's nginx with the repo's docker/nginx.conf, both on 127.0.0.1:
normal jobs (plain and chunked), previews, artifacts and the page go through; an oversized
body, a chunked body over the cap, a huge header, a slow head and a slow body are stopped
at nginx and never reach procbaked. Exit 77 (skipped) when nginx is not installed.
usage: nginx_test.py PROCBAKED SOURCE_DIR"""
import hashlib
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
import common  # noqa: E402

c = common.Checker("nginx_test")


def nginx_conf(src, prefix, listen, upstream):
    """docker/nginx.conf with only its "# test:" lines moved to 127.0.0.1 and `prefix`."""
    with open(os.path.join(src, "docker", "nginx.conf")) as f:
        text = f.read()
    repl = {
        "pid": "pid %s/nginx.pid;" % prefix,
        "access_log": "access_log %s/access.log;" % prefix,
        "body temp": "client_body_temp_path %s/body;" % prefix,
        "proxy temp": "proxy_temp_path %s/proxy;" % prefix,
        "upstream": "server 127.0.0.1:%d;" % upstream,
        "listen": "listen 127.0.0.1:%d;" % listen,
    }
    out = []
    for line in text.splitlines():
        m = re.search(r"#\s*test:\s*(.+)$", line)
        if m:
            indent = line[:len(line) - len(line.lstrip())]
            line = indent + repl[m.group(1).strip()]
        out.append(line)
    # Debian's nginx as root drops to this user; the temp folders are world-writable.
    out.insert(0, "user nobody nogroup;")
    return "\n".join(out) + "\n"


class Front:
    def __init__(self, port):
        self.port = port


def raw_exchange(port, data, timeout=15, wait_close=True):
    """Sends bytes, returns (response bytes, seconds until the server closed or answered)."""
    s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    t0 = time.monotonic()
    try:
        s.sendall(data)
        got = b""
        while True:
            try:
                b = s.recv(65536)
            except socket.timeout:
                break
            except ConnectionResetError:
                break
            if not b:
                break
            got += b
            if not wait_close and b"\r\n\r\n" in got:
                break
        return got, time.monotonic() - t0
    finally:
        s.close()


def daemon_requests(d):
    """Request lines procbaked logged (one per request)."""
    return len(re.findall(r"\] (GET|POST|DELETE|PUT|HEAD) /", d.tail(10 ** 7)))


def main():
    procbaked, src = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    nginx = shutil.which("nginx") or ("/usr/sbin/nginx" if os.path.exists("/usr/sbin/nginx") else None)
    if not nginx:
        print("SKIP: nginx is not installed (scripts/deps.sh test installs it)")
        sys.exit(77)
    tmp = common.tmpdir("procbake-nginx-")
    d = None
    ng = None
    try:
        os.chmod(tmp, 0o755)
        prefix = os.path.join(tmp, "nginx")
        for sub in ("", "body", "proxy"):
            os.makedirs(os.path.join(prefix, sub), exist_ok=True)
            os.chmod(os.path.join(prefix, sub), 0o777)
        data = os.path.join(tmp, "data")
        os.makedirs(data)
        d = common.Daemon(procbaked, data, auth=True).start()
        port = common.free_port()
        conf = os.path.join(prefix, "nginx.conf")
        with open(conf, "w") as f:
            f.write(nginx_conf(src, prefix, port, d.port))
        t = subprocess.run([nginx, "-t", "-p", prefix, "-c", conf], capture_output=True, text=True, timeout=20)
        c.check(t.returncode == 0, "nginx -t accepts docker/nginx.conf: " + t.stderr[-800:])
        nlog = open(os.path.join(prefix, "stderr.log"), "wb")
        ng = subprocess.Popen([nginx, "-p", prefix, "-c", conf, "-g", "daemon off;"], stdout=nlog, stderr=nlog)
        front = Front(port)
        deadline = time.time() + 10
        while time.time() < deadline:
            try:
                st, _, _ = common.request(front, "GET", "/healthz", timeout=1)
                if st == 200:
                    break
            except OSError:
                time.sleep(0.05)
        tok = common.TOKENS["alice"]

        # Normal traffic goes through.
        st, hd, body = common.submit(front, common.small_job(), token=tok)
        c.check(st == 202, "job through nginx: %s %s" % (st, body))
        if st == 202:
            j = common.wait_state(front, body["id"], token=tok, timeout=60)
            c.check(j["state"] == "succeeded", "job state through nginx: %s" % j["state"])
            st, hd, lst = common.request(front, "GET", "/v1/jobs/%s/artifacts" % body["id"], token=tok)
            arts = json.loads(lst)["artifacts"]
            a = [x for x in arts if x["name"] == "refined.png"][0]
            st, hd, png = common.request(front, "GET", a["url"], token=tok)
            c.check(st == 200 and hashlib.sha256(png).hexdigest() == a["sha256"], "artifact through nginx, sha256")
        body, ctype = common.multipart([("job", "job.json", json.dumps(common.small_job()).encode(), "application/json"),
                                        ("texture", "t.png", common.png(8, 8), "image/png")])
        st, hd, img = common.request(front, "POST", "/v1/preview", body, {"Content-Type": ctype}, tok)
        c.check(st == 200 and img[:8] == b"\x89PNG\r\n\x1a\n", "preview through nginx: %s" % st)
        st, hd, page = common.request(front, "GET", "/")
        c.check(st == 200 and b"procbake" in page, "the page through nginx: %s" % st)
        st, _, _ = common.request(front, "GET", "/metrics")
        c.check(st == 200, "/metrics from 127.0.0.1: %s" % st)

        # A chunked upload under the cap: nginx buffers it and hands procbaked a Content-Length.
        chunks = b"%x\r\n%s\r\n0\r\n\r\n" % (len(body), body)
        req = (b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + tok.encode() +
               b"\r\nContent-Type: " + ctype.encode() + b"\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n" + chunks)
        got, _ = raw_exchange(port, req)
        c.check(common.status_of(got) == 202, "small chunked job through nginx: %r" % got[:200])

        # Stopped at nginx: the daemon never logs these requests.
        before = daemon_requests(d)
        big = (b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
               b"Content-Length: 104857600\r\nConnection: close\r\n\r\n" + b"x" * 1000)
        got, _ = raw_exchange(port, big)
        c.check(common.status_of(got) == 413, "oversized Content-Length: 413 at nginx: %r" % got[:120])
        chunked = (b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
                   b"Transfer-Encoding: chunked\r\nConnection: close\r\n\r\n" + b"6400000\r\n" + b"x" * 4096)
        got, _ = raw_exchange(port, chunked)
        c.check(common.status_of(got) == 413, "chunked body over the cap: 413 at nginx: %r" % got[:120])
        huge = b"GET /v1/jobs HTTP/1.1\r\nHost: x\r\nX-Flood: " + b"a" * 40000 + b"\r\nConnection: close\r\n\r\n"
        got, _ = raw_exchange(port, huge)
        c.check(common.status_of(got) in (400, 431, 494), "huge header: refused at nginx: %r" % got[:120])
        line = b"GET /" + b"a" * 40000 + b" HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n"
        got, _ = raw_exchange(port, line)
        c.check(common.status_of(got) == 414, "huge request line: 414 at nginx: %r" % got[:120])

        # Slow clients, at the same time: a head that never ends, a body that stalls.
        results = {}

        def slow(name, data):
            results[name] = raw_exchange(port, data, timeout=30)
        slow_head = b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nX-A: 1\r\n"
        slow_body = (b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
                     b"Content-Length: 5000\r\n\r\n" + b"x" * 100)
        threads = [threading.Thread(target=slow, args=("head", slow_head)),
                   threading.Thread(target=slow, args=("body", slow_body))]
        for th in threads:
            th.start()
        # Meanwhile others are served at once.
        t0 = time.monotonic()
        st, _, _ = common.request(front, "GET", "/healthz", timeout=5)
        c.check(st == 200 and time.monotonic() - t0 < 1.0, "healthz stays fast while slow clients wait")
        for th in threads:
            th.join(40)
        got, secs = results.get("head", (b"", 99))
        c.check(secs < 9, "slow head closed by nginx after %.1f s (client_header_timeout 5s)" % secs)
        got, secs = results.get("body", (b"", 99))
        c.check(secs < 15 and common.status_of(got) in (None, 408), "slow body closed by nginx after %.1f s: %r" % (secs, got[:60]))
        after = daemon_requests(d)
        c.check(after == before, "procbaked saw none of the refused requests (%d → %d logged)" % (before, after))
        print("nginx: slow head closed after %.1f s, slow body after %.1f s" % (results["head"][1], results["body"][1]))
    finally:
        if ng:
            ng.terminate()
            try:
                ng.wait(10)
            except subprocess.TimeoutExpired:
                ng.kill()
        common.finish(d, c, tmp)
    c.done()


if __name__ == "__main__":
    main()
