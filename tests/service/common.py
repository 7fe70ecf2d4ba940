"""Shared helpers of the service tests: start procbaked on a free 127.0.0.1 port with a
real SQLite file, talk HTTP with the standard library, write tiny PNGs.

Every helper has a timeout; every daemon is stopped by the test that started it."""
import hashlib
import http.client
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
import uuid
import zlib

TOKENS = {"alice": "tok-alice-0123456789abcdef", "bob": "tok-bob-0123456789abcdef0"}


def parse_args():
    """argv: PROCBAKED PROCBAKE SOURCE_DIR"""
    if len(sys.argv) < 4:
        sys.exit("usage: %s PROCBAKED PROCBAKE SOURCE_DIR" % sys.argv[0])
    return tuple(os.path.abspath(a) for a in sys.argv[1:4])


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Daemon:
    def __init__(self, procbaked, data_dir, auth=True, args=()):
        self.exe = procbaked
        self.data = data_dir
        self.args = list(args)
        self.auth = auth
        self.proc = None
        self.port = None
        self.log_path = os.path.join(os.path.dirname(data_dir.rstrip("/")), "procbaked-%s.log" % os.path.basename(data_dir))
        if auth:
            self.tokens_path = os.path.join(os.path.dirname(data_dir.rstrip("/")), "tokens.txt")
            with open(self.tokens_path, "w") as f:
                f.write("# test tokens\n")
                for tenant, tok in TOKENS.items():
                    f.write("%s %s\n" % (tok, tenant))

    def start(self, timeout=15):
        self.port = free_port()
        cmd = [self.exe, "--listen", "127.0.0.1:%d" % self.port, "--data", self.data] + self.args
        cmd += ["--tokens", self.tokens_path] if self.auth else ["--insecure-no-auth"]
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=self.log)
        deadline = time.time() + timeout
        while time.time() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError("procbaked exited with %s; log:\n%s" % (self.proc.returncode, self.tail()))
            try:
                st, _, _ = request(self, "GET", "/healthz", timeout=1)
                if st == 200:
                    return self
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError("procbaked did not answer /healthz; log:\n" + self.tail())

    def tail(self, n=4000):
        try:
            with open(self.log_path, "rb") as f:
                return f.read()[-n:].decode("utf-8", "replace")
        except OSError:
            return ""

    def stop(self, timeout=20):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                raise RuntimeError("procbaked did not stop within %d s of SIGTERM" % timeout)
        rc = self.proc.returncode if self.proc else 0
        self.proc = None
        return rc

    def kill9(self):
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait()
        self.proc = None

    @property
    def url(self):
        return "http://127.0.0.1:%d" % self.port


def request(d, method, path, body=None, headers=None, token=None, timeout=30):
    """One request on a fresh connection: (status, headers {lowercase: value}, body bytes)."""
    conn = http.client.HTTPConnection("127.0.0.1", d.port, timeout=timeout)
    h = dict(headers or {})
    if token:
        h["Authorization"] = "Bearer " + token
    try:
        conn.request(method, path, body=body, headers=h)
        r = conn.getresponse()
        data = r.read()
        return r.status, {k.lower(): v for k, v in r.getheaders()}, data
    finally:
        conn.close()


def raw(d, data, timeout=10, read_all=True):
    """Sends raw bytes and returns what came back (until close or timeout)."""
    s = socket.create_connection(("127.0.0.1", d.port), timeout=timeout)
    try:
        try:
            s.sendall(data)
        except OSError:
            pass
        out = b""
        while True:
            try:
                chunk = s.recv(65536)
            except (socket.timeout, ConnectionResetError):
                break
            if not chunk:
                break
            out += chunk
            if not read_all and b"\r\n\r\n" in out:
                break
        return out
    finally:
        s.close()


def status_of(raw_response):
    try:
        return int(raw_response.split(b" ", 2)[1])
    except (IndexError, ValueError):
        return None


def multipart(parts, boundary=None):
    """parts: list of (name, filename, bytes, content_type). Returns (body, content_type)."""
    boundary = boundary or "pb" + uuid.uuid4().hex
    out = b""
    for name, filename, data, ctype in parts:
        out += b"--" + boundary.encode() + b"\r\n"
        disp = 'form-data; name="%s"' % name
        if filename:
            disp += '; filename="%s"' % filename
        out += ("Content-Disposition: %s\r\n" % disp).encode()
        if ctype:
            out += ("Content-Type: %s\r\n" % ctype).encode()
        out += b"\r\n" + data + b"\r\n"
    out += b"--" + boundary.encode() + b"--\r\n"
    return out, "multipart/form-data; boundary=" + boundary


def png_chunk(tag, data):
    """One PNG chunk: length, tag, data, CRC-32 of tag and data (PNG spec §5.3)."""
    c = struct.pack(">I", len(data)) + tag + data
    return c + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def png_file(w, h, idat, color_type=2):
    """A PNG of 8-bit samples (colour type 2: RGB, 0: grey) around compressed IDAT data."""
    ihdr = struct.pack(">IIBBBBB", w, h, 8, color_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", idat) + png_chunk(b"IEND", b"")


def png(w, h, pixel=lambda x, y: (40 + 20 * x % 200, 80 + 15 * y % 160, 160)):
    """An 8-bit RGB PNG, written by hand (zlib + struct); pixel(x, y) -> (r, g, b) in 0..255,
    row 0 the top row. The one PNG writer of the Python tests (tests/clients/tinypng.py too)."""
    rows = b"".join(b"\x00" + b"".join(bytes(pixel(x, y)) for x in range(w)) for y in range(h))
    return png_file(w, h, zlib.compress(rows))


def png_header_only(w, h):
    """A PNG whose header claims w×h but whose data is a few bytes (a decompression bomb's shape)."""
    return png_file(w, h, zlib.compress(b"\x00" * 64))


def small_job(**over):
    j = {"texture": "t.png", "output": {"scale": 4}, "interpolation": {"mode": "bilinear"},
         "materials": [{"function": "water", "coef": 0.5}], "outputs": ["refined"], "seed": 3}
    j.update(over)
    return j


def submit(d, job, images=None, token=None, key=None, extra_headers=None, timeout=30):
    """POST /v1/jobs with the job (dict or bytes) and images {part: bytes}."""
    if images is None:
        images = {"texture": png(8, 8)}
    jb = job if isinstance(job, bytes) else json.dumps(job).encode()
    parts = [("job", "job.json", jb, "application/json")]
    parts += [(k, k + ".png", v, "image/png") for k, v in images.items()]
    body, ctype = multipart(parts)
    h = {"Content-Type": ctype}
    if key:
        h["Idempotency-Key"] = key
    h.update(extra_headers or {})
    st, hd, data = request(d, "POST", "/v1/jobs", body, h, token, timeout)
    try:
        return st, hd, json.loads(data)
    except ValueError:
        return st, hd, data


def wait_state(d, job_id, token=None, states=("succeeded", "failed", "canceled"), timeout=60):
    deadline = time.time() + timeout
    while time.time() < deadline:
        st, _, data = request(d, "GET", "/v1/jobs/" + job_id, token=token)
        if st == 200:
            j = json.loads(data)
            if j["state"] in states:
                return j
        time.sleep(0.1)
    raise AssertionError("job %s did not reach %s within %d s" % (job_id, states, timeout))


class Checker:
    """Counts checks; prints each failure; exit code 1 when any failed."""
    def __init__(self, name):
        self.name, self.passed, self.failed = name, 0, 0
        self.t0 = time.time()

    def check(self, cond, what):
        if cond:
            self.passed += 1
        else:
            self.failed += 1
            print("FAIL: " + what, flush=True)
        return cond

    def done(self):
        print("%s: %d checks passed, %d failed, %.1f s" % (self.name, self.passed, self.failed, time.time() - self.t0))
        sys.exit(1 if self.failed else 0)


def sha(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def files(d):
    """Every file below d (relative name) → its sha256."""
    out = {}
    for base, _, names in os.walk(d):
        for n in names:
            p = os.path.join(base, n)
            out[os.path.relpath(p, d)] = sha(p)
    return out


def tmpdir(prefix):
    return tempfile.mkdtemp(prefix=prefix)


def cleanup(path):
    shutil.rmtree(path, ignore_errors=True)


def finish(d, c, root, clean_exit=False):
    """The end of a service test (in its finally): stops the daemon (with clean_exit,
    checks that SIGTERM made it exit 0), prints the tail of its log when a check failed,
    removes the test's folder. `d` None: the daemon never started; only the folder goes."""
    rc = d.stop() if d else None
    if clean_exit:
        c.check(rc == 0, "SIGTERM → exit 0, got %s" % rc)
    if c.failed and d:
        print(d.tail())
    cleanup(root)
