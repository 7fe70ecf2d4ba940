"""Bad-input matrix: every case answers its status with application/problem+json whose
`field` names the culprit and whose `detail` names it too; nothing leaks a server path.
The daemon runs with a 1 MiB upload cap so the oversized cases stay small."""
import http.server
import json
import os
import socket
import struct
import subprocess
import threading
import time
import zlib

from common import (Checker, Daemon, TOKENS, finish, multipart, parse_args, png, png_header_only, raw, request,
                    small_job, status_of, submit, tmpdir, wait_state)

procbaked, procbake, src = parse_args()
c = Checker("bad_input")
root = tmpdir("pb-bad-")
CAP = 1 << 20
tok = TOKENS["alice"]
d = Daemon(procbaked, os.path.join(root, "data"), args=["--max-upload-bytes", str(CAP), "--max-lut-size", "1024",
                                                        "--max-octaves", "8"]).start()


def vm_kb(daemon, key):
    with open("/proc/%d/status" % daemon.proc.pid) as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    return 0


def expect(what, st, body, status, field, hd=None):
    try:
        p = json.loads(body)
    except ValueError:
        p = {}
    ok = st == status and p.get("status") == status and p.get("field") == field
    if hd is not None:
        ok = ok and hd.get("content-type") == "application/problem+json"
    detail = p.get("detail", "")
    key = field.split(".")[-1].split("[")[0]
    ok = ok and key.lower() in detail.lower()
    ok = ok and root not in detail and "/tmp" not in detail
    c.check(ok, "%s: want %d field %r, got %d %s" % (what, status, field, st, body[:300]))


def png_chunk(tag, data):
    c = struct.pack(">I", len(data)) + tag + data
    return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


class FakeServer:
    """A server that is not procbaked: answers every GET 200 with `routes[path]` (bytes,
    content type), HTML for any other path. For the CLI's handling of bad answers."""
    def __init__(self, routes):
        outer = self
        self.routes = routes

        class H(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                body, ctype = outer.routes.get(self.path, (b"<html><body>It works!</body></html>", "text/html"))
                self.send_response(200)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *a):
                pass
        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), H)
        self.url = "http://127.0.0.1:%d" % self.httpd.server_address[1]
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def cli_against_fake_servers():
    """procbake status/fetch/cancel against servers that send HTML or JSON of the wrong
    shape: exit 1 with a message, never an uncaught exception (abort, exit 134)."""
    out = os.path.join(root, "fetched")
    cases = [
        ("HTML everywhere", {}),
        ("listing name is a number",
         {"/v1/jobs/j1": (json.dumps({"id": "j1", "state": 5, "progress": "x"}).encode(), "application/json"),
          "/v1/jobs/j1/artifacts": (json.dumps({"id": "j1", "artifacts": [{"name": 7, "sha256": 1}]}).encode(),
                                    "application/json")}),
        ("artifacts entries are not objects",
         {"/v1/jobs/j1": (json.dumps({"id": 1, "state": "failed", "error": {"message": 3}}).encode(),
                          "application/json"),
          "/v1/jobs/j1/artifacts": (json.dumps({"artifacts": ["refined.png", None]}).encode(), "application/json")}),
        ("JSON array", {"/v1/jobs/j1": (b"[1, 2]", "application/json"),
                        "/v1/jobs/j1/artifacts": (b'{"artifacts": 5}', "application/json")}),
    ]
    for label, routes in cases:
        fake = FakeServer(routes)
        try:
            for cmd in (["status", "j1"], ["fetch", "j1", "--out", out]):
                r = subprocess.run([procbake] + cmd + ["--server", fake.url], capture_output=True, text=True,
                                   timeout=60)
                c.check(r.returncode == 1 and (r.stdout + r.stderr).strip() and "terminate" not in r.stderr,
                        "%s: procbake %s: want exit 1 with a message, got %d %r" %
                        (label, cmd[0], r.returncode, r.stderr[-300:]))
        finally:
            fake.close()


def job_case(what, job_bytes, status, field, images=None):
    st, hd, p = submit(d, job_bytes, images, token=tok)
    expect(what, st, json.dumps(p).encode() if isinstance(p, dict) else p, status, field, hd)


def preview(job, images):
    parts = [("job", "job.json", json.dumps(job).encode(), "application/json")]
    parts += [(k, k + ".png", v, "image/png") for k, v in images.items()]
    body, ctype = multipart(parts)
    return request(d, "POST", "/v1/preview", body, {"Content-Type": ctype}, tok)


def job_and_image_cases():
    """The job JSON and its images: each refused naming the field, images from their header."""
    # The job JSON.
    job_case("malformed JSON", b'{"texture": "t.png", ', 400, "job")
    job_case("unknown key", json.dumps(small_job(colour="red")).encode(), 422, "colour")
    job_case("wrong type", json.dumps(small_job(seed="seven")).encode(), 422, "seed")
    job_case("NaN", b'{"texture": "t.png", "seed": NaN}', 400, "job")
    job_case("1e999", b'{"texture": "t.png", "output": {"scale": 1e999}}', 422, "output.scale")
    job_case("out of range", json.dumps(small_job(output={"scale": 1000})).encode(), 422, "output.scale")
    job_case("bad enum", json.dumps(small_job(interpolation={"mode": "cubic"})).encode(), 422, "interpolation.mode")
    job_case("lut over the server's limit", json.dumps(small_job(lut={"size": 2048})).encode(), 413, "lut.size")
    job_case("octaves over the server's limit",
             json.dumps(small_job(materials=[{"function": "fbm", "octaves": 10, "coef": 0.5}])).encode(), 422,
             "materials[0].octaves")
    job_case("output pixels over the limit", json.dumps(small_job(output={"width": 60000, "height": 60000})).encode(),
             413, "output")
    job_case("job is not an object", b'[1, 2]', 422, "job")

    # Images.
    job_case("corrupt PNG", json.dumps(small_job()).encode(), 422, "texture",
             {"texture": b"\x89PNG\r\n\x1a\n" + os.urandom(200)})
    job_case("not an image", json.dumps(small_job()).encode(), 422, "texture", {"texture": b"hello world"})
    job_case("0x0 image", json.dumps(small_job()).encode(), 422, "texture", {"texture": png_header_only(0, 0)})
    # Refused from its header: the daemon's peak resident memory grows by far less than
    # the 40 GB a decode would take (a work count from /proc, not a timing).
    hwm0 = vm_kb(d, "VmHWM")
    job_case("header claims 100000x100000", json.dumps(small_job()).encode(), 413, "texture",
             {"texture": png_header_only(100000, 100000)})
    c.check(vm_kb(d, "VmHWM") - hwm0 < 100 * 1024, "the bomb was refused from its header (peak RSS +%d kB)" %
            (vm_kb(d, "VmHWM") - hwm0))
    job_case("missing texture part", json.dumps(small_job()).encode(), 422, "texture", {})
    job_case("part the job does not name", json.dumps(small_job()).encode(), 422, "heightfield",
             {"texture": png(8, 8), "heightfield": png(8, 8)})
    job_case("unknown part", json.dumps(small_job()).encode(), 422, "extra", {"texture": png(8, 8), "extra": b"x"})
    body, ctype = multipart([("texture", "t.png", png(8, 8), "image/png")])
    st, hd, data = request(d, "POST", "/v1/jobs", body, {"Content-Type": ctype}, tok)
    expect("missing job part", st, data, 422, "job", hd)

    # A part name that is not UTF-8: a problem naming it (escaped), never a 500.
    B = "pbnonutf8"
    body = (b"--" + B.encode() + b'\r\nContent-Disposition: form-data; name="\xff\xfe"\r\n\r\nx\r\n' +
            b"--" + B.encode() + b'\r\nContent-Disposition: form-data; name="job"\r\n\r\n' +
            json.dumps(small_job()).encode() + b"\r\n--" + B.encode() + b"--\r\n")
    st, hd, data = request(d, "POST", "/v1/jobs", body, {"Content-Type": "multipart/form-data; boundary=" + B}, tok)
    try:
        p = json.loads(data.decode("utf-8"))
    except ValueError:
        p = {}
    c.check(400 <= st < 500 and hd.get("content-type") == "application/problem+json" and
            isinstance(p.get("field"), str) and p.get("field") and p.get("status") == st,
            "part named \\xff\\xfe: want a 4xx problem with a field, got %d %r" % (st, data[:300]))

    # Output limits are applied from the image header, before anything is decoded: a
    # header-only PNG (its data would not decode) must be refused for its output size.
    job_case("job output over max-output-pixels, refused before decoding",
             json.dumps(small_job(output={"scale": 2})).encode(), 413, "output",
             {"texture": png_header_only(8000, 8000)})

    st, hd, data = preview(small_job(output={"scale": 1}), {"texture": png_header_only(4096, 4096)})
    expect("preview output over preview-max-side, refused before decoding", st, data, 413, "output", hd)
    # A real (solid colour, so tiny) 4096² PNG at scale 1: refused quickly, not decoded.
    row = b"\x00" + bytes((90, 120, 200)) * 4096
    ihdr = struct.pack(">IIBBBBB", 4096, 4096, 8, 2, 0, 0, 0)
    big = (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", zlib.compress(row * 4096, 9)) +
           png_chunk(b"IEND", b""))
    c.check(len(big) < CAP, "the solid 4096x4096 PNG is small (%d bytes)" % len(big))
    t0 = time.time()
    hwm0 = vm_kb(d, "VmHWM")
    st, hd, data = preview(small_job(output={"scale": 1}), {"texture": big})
    dt = time.time() - t0
    expect("preview of a 4096x4096 texture at scale 1", st, data, 413, "output", hd)
    # Not decoded: a decode would take 4096² × 16 bytes = 256 MB more at its peak.
    grown = vm_kb(d, "VmHWM") - hwm0
    c.check(grown < 100 * 1024, "the 4096x4096 preview was refused before decoding (peak RSS +%d kB)" % grown)
    print("preview 4096x4096 refused in %.3f s, peak RSS +%d kB" % (dt, grown))


def preview_cases():
    """Previews: their own LUT limit, and the slot taken before the body is read."""
    # Previews bound the LUT stage (it has no progress callback, so no timeout stops it).
    st, hd, data = preview(small_job(lut={"size": 4096}), {"texture": png(8, 8)})
    expect("preview lut.size 4096", st, data, 413, "lut.size", hd)
    c.check(b"4096" in data and b"512" in data, "the preview lut.size message names 4096 and 512: %r" % data[:300])
    st, hd, data = preview(small_job(lut={"size": 1024}), {"texture": png(8, 8)})
    expect("preview lut.size 1024 (a job may)", st, data, 413, "lut.size", hd)
    c.check(b"preview" in data and b"512" in data, "the message says previews allow 512: %r" % data[:300])
    st, _, p = submit(d, small_job(lut={"size": 1024}), token=tok)
    c.check(st == 202, "a job may use lut.size 1024: %d %s" % (st, p))

    # The preview slot is taken before the body is read: two uploads that stall hold both
    # slots (max-previews 2), a third preview is answered 503 + Retry-After at once.
    stalled = []
    for _ in range(2):
        s = socket.create_connection(("127.0.0.1", d.port), timeout=10)
        s.sendall(("POST /v1/preview HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer %s\r\n"
                   "Content-Type: multipart/form-data; boundary=x\r\nContent-Length: 5000\r\n\r\n" % tok).encode())
        stalled.append(s)
    time.sleep(0.5)
    st, hd, data = preview(small_job(), {"texture": png(8, 8)})
    expect("third preview while two uploads hold the slots", st, data, 503, "preview", hd)
    c.check(hd.get("retry-after") == "1", "busy preview has Retry-After: %s" % hd)
    for s in stalled:
        s.close()
    deadline = time.time() + 10
    while True:
        st, hd, data = preview(small_job(), {"texture": png(8, 8)})
        if st != 503 or time.time() > deadline:
            break
        time.sleep(0.1)
    c.check(st == 200 and hd.get("content-type") == "image/png", "preview works once the slots are free: %d" % st)


def request_cases():
    """The request itself: content types, multipart, Idempotency-Key, sizes, heads, floods."""
    # The request itself.
    st, hd, data = request(d, "POST", "/v1/jobs", json.dumps(small_job()), {"Content-Type": "application/json"}, tok)
    expect("wrong Content-Type", st, data, 415, "Content-Type", hd)
    body, _ = multipart([("job", None, b"{}", None)])
    st, hd, data = request(d, "POST", "/v1/jobs", body, {"Content-Type": "multipart/form-data"}, tok)
    expect("multipart without boundary", st, data, 415, "Content-Type", hd)
    st, hd, data = request(d, "POST", "/v1/jobs", b"--x\r\nno headers end", {"Content-Type": "multipart/form-data; boundary=x"}, tok)
    expect("broken multipart", st, data, 400, "body", hd)
    job_case_key = submit(d, small_job(), token=tok, key="bad key with spaces")
    expect("bad Idempotency-Key", job_case_key[0], json.dumps(job_case_key[2]).encode(), 400, "Idempotency-Key")

    auth = "Authorization: Bearer %s\r\n" % tok
    head = "POST /v1/jobs HTTP/1.1\r\nHost: x\r\n" + auth
    r = raw(d, (head + "Content-Type: multipart/form-data; boundary=x\r\nContent-Length: %d\r\n\r\n" % (2 * CAP)).encode())
    expect("oversized upload (Content-Length)", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 413, "Content-Length")
    r = raw(d, (head + "Content-Type: multipart/form-data; boundary=x\r\n\r\n").encode())
    expect("body without Content-Length", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 411, "Content-Length")
    # Chunked over the cap: 1.5 MiB in 64 KiB chunks.
    chunk = b"a" * 65536
    payload = (head + "Content-Type: multipart/form-data; boundary=x\r\nTransfer-Encoding: chunked\r\n\r\n").encode()
    payload += (b"%x\r\n" % len(chunk) + chunk + b"\r\n") * 24 + b"0\r\n\r\n"
    r = raw(d, payload, timeout=20)
    expect("chunked upload over the cap", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 413, "body")
    # Chunked under the cap is a streamed upload and works.
    body, ctype = multipart([("job", None, json.dumps(small_job()).encode(), "application/json"),
                             ("texture", "t.png", png(8, 8), "image/png")])
    chunks = b"".join(b"%x\r\n" % len(body[i:i + 1000]) + body[i:i + 1000] + b"\r\n" for i in range(0, len(body), 1000))
    r = raw(d, (head + "Content-Type: %s\r\nTransfer-Encoding: chunked\r\nConnection: close\r\n\r\n" % ctype).encode() +
            chunks + b"0\r\n\r\n")
    c.check(status_of(r) == 202, "chunked upload under the cap → 202: %s" % r[:300])
    r = raw(d, (head + "Content-Type: x\r\nTransfer-Encoding: gzip\r\n\r\n").encode())
    expect("Transfer-Encoding gzip", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 501, "Transfer-Encoding")
    st, hd, data = request(d, "POST", "/v1/jobs", b"x" * 10, {"Content-Type": "multipart/form-data; boundary=x",
                                                               "Content-Encoding": "gzip"}, tok)
    expect("Content-Encoding gzip", st, data, 415, "Content-Encoding", hd)
    r = raw(d, ("GET /healthz HTTP/1.1\r\nHost: x\r\n" + "".join("X-H%d: v\r\n" % i for i in range(200)) + "\r\n").encode())
    expect("header flood", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 431, "headers")
    r = raw(d, b"GET /" + b"a" * 100000 + b" HTTP/1.1\r\nHost: x\r\n\r\n")
    expect("100 KB request line", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 414, "path")
    # One header line over httplib's 8192-byte line limit: 431 like any oversized head (D6).
    r = raw(d, b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + b"a" * (1 << 20) + b"\r\n\r\n")
    expect("1 MB header line", status_of(r), r.split(b"\r\n\r\n", 1)[-1], 431, "headers")
    st, _, _ = request(d, "GET", "/healthz", timeout=2)
    c.check(st == 200, "healthy after the floods")


def artifact_and_route_cases():
    """Artifact names that leave the job's folder, a planted symlink, unknown routes and pages."""
    # Artifact names that try to leave the job's folder.
    st, hd, p = submit(d, small_job(), token=tok)
    jid = p["id"]
    wait_state(d, jid, token=tok)
    for name in ("../x", "..%2fjobs.sqlite", "%2e%2e/jobs.sqlite", "%2e%2e%2f%2e%2e%2fjobs.sqlite", "/etc/passwd",
                 "%2fetc%2fpasswd", "luts/../../x", ".hidden", "refined.png%00.txt"):
        for path in ("/v1/jobs/%s/artifacts/%s" % (jid, name),):
            st, hd, data = request(d, "GET", path, token=tok)
            expect("artifact name " + name, st, data, 400, "name", hd)
    st, hd, data = request(d, "GET", "/v1/jobs/%s/artifacts/nothing.png" % jid, token=tok)
    expect("unknown artifact", st, data, 404, "name", hd)
    c.check(b"refined.png" in data, "the 404 lists the valid names")
    st, hd, data = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % jid, token=tok)
    c.check(st == 200, "a good name still works")
    # A symlink planted under out/ (someone with write access to the data folder), with
    # the artifact's size: refused, never served with the stored ETag (D7).
    out = os.path.join(root, "data", "jobs", jid, "out")
    size = os.path.getsize(os.path.join(out, "refined.png"))
    decoy = os.path.join(root, "decoy.bin")
    with open(decoy, "wb") as f:
        f.write(b"s" * size)
    os.rename(os.path.join(out, "refined.png"), os.path.join(out, "refined.png.orig"))
    os.symlink(decoy, os.path.join(out, "refined.png"))
    st, hd, data = request(d, "GET", "/v1/jobs/%s/artifacts/refined.png" % jid, token=tok)
    c.check(st == 500 and hd.get("content-type") == "application/problem+json" and b"sss" not in data,
            "a same-size symlink artifact is refused: %d %r" % (st, data[:120]))
    os.remove(os.path.join(out, "refined.png"))
    os.rename(os.path.join(out, "refined.png.orig"), os.path.join(out, "refined.png"))
    st, hd, data = request(d, "GET", "/v1/jobs/..%2f..%2fetc", token=tok)
    c.check(st == 404, "job id with ../ → 404, got %d" % st)
    st, hd, data = request(d, "GET", "/v1/nothing", token=tok)
    c.check(st == 404 and hd.get("content-type") == "application/problem+json", "unknown route → 404 problem")
    # The tuning page's files are served without a token; an unknown page path is a 404
    # problem naming the path (issue 12: a second static route once answered these bare).
    st, hd, data = request(d, "GET", "/")
    c.check(st == 200 and hd.get("content-type", "").startswith("text/html"), "GET / serves the page: %d" % st)
    for path in ("/nosuch.html", "/sample/nosuch.png", "/index.htm"):
        st, hd, data = request(d, "GET", path)
        expect("unknown static path " + path, st, data, 404, "path", hd)
        c.check(b"urn:procbake:problem:not-found" in data and path.encode() in data,
                "unknown static path %s names itself in a not-found problem: %r" % (path, data[:200]))


try:
    job_and_image_cases()
    preview_cases()
    request_cases()
    artifact_and_route_cases()
    cli_against_fake_servers()
finally:
    finish(d, c, root)
c.done()
