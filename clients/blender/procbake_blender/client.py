"""HTTP client of procbaked (docs/api.md) for the add-on: standard library only, no bpy,
so it runs on a worker thread and in tests outside Blender.

Every call has a timeout; errors are ProcbakeError with the server's problem detail."""
import hashlib
import json
import os
import tempfile
import urllib.error
import urllib.request
import uuid

TIMEOUT_S = 30


class ProcbakeError(Exception):
    """A failed call: HTTP status (0 when the server could not be reached) and a message."""

    def __init__(self, status, message):
        super().__init__(message)
        self.status = status
        self.message = message


def _multipart(parts):
    """parts: [(name, filename, bytes, content_type)] -> (body, content type)."""
    boundary = "procbake" + uuid.uuid4().hex
    out = []
    for name, filename, data, ctype in parts:
        out.append(b"--" + boundary.encode() + b"\r\n")
        disp = 'form-data; name="%s"; filename="%s"' % (name, filename)
        out.append(("Content-Disposition: %s\r\nContent-Type: %s\r\n\r\n" % (disp, ctype)).encode())
        out.append(data + b"\r\n")
    out.append(b"--" + boundary.encode() + b"--\r\n")
    return b"".join(out), "multipart/form-data; boundary=" + boundary


class Client:
    def __init__(self, server_url, token=""):
        self.base = server_url.rstrip("/")
        if not (self.base.startswith("http://") or self.base.startswith("https://")):
            raise ProcbakeError(0, "server URL %r: must start with http:// or https://" % server_url)
        self.token = token

    def _request(self, method, path, body=None, headers=None, timeout=TIMEOUT_S):
        h = dict(headers or {})
        if self.token:
            h["Authorization"] = "Bearer " + self.token
        req = urllib.request.Request(self.base + path, data=body, method=method, headers=h)
        try:
            with urllib.request.urlopen(req, timeout=timeout) as r:
                return r.status, dict(r.headers), r.read()
        except urllib.error.HTTPError as e:
            data = e.read()
            detail = data.decode("utf-8", "replace")
            try:
                detail = json.loads(data).get("detail", detail)
            except ValueError:
                pass
            raise ProcbakeError(e.code, "HTTP %d: %s" % (e.code, detail)) from None
        except (urllib.error.URLError, OSError) as e:
            raise ProcbakeError(0, "cannot reach %s: %s" % (self.base, getattr(e, "reason", e))) from None

    def _json(self, method, path, **kw):
        _, _, data = self._request(method, path, **kw)
        return json.loads(data)

    def submit(self, job, images, idempotency_key=None):
        """job: dict; images: {"texture": bytes, ...} named as the job's keys. -> job id."""
        parts = [("job", "job.json", json.dumps(job).encode(), "application/json")]
        parts += [(k, k + ".png", v, "application/octet-stream") for k, v in images.items()]
        body, ctype = _multipart(parts)
        headers = {"Content-Type": ctype, "Idempotency-Key": idempotency_key or "blender-" + uuid.uuid4().hex}
        return self._json("POST", "/v1/jobs", body=body, headers=headers)["id"]

    def status(self, job_id):
        return self._json("GET", "/v1/jobs/" + job_id)

    def cancel(self, job_id):
        """Stops an active job; never removes one (DELETE ?keep=true, docs/api.md: a plain
        DELETE deletes a finished job). A job that finished before the cancel arrived
        answers 409: nothing to stop, None is returned and polling sees its final state."""
        try:
            return self._json("DELETE", "/v1/jobs/%s?keep=true" % job_id)
        except ProcbakeError as e:
            if e.status == 409:
                return None
            raise

    def artifacts(self, job_id):
        return self._json("GET", "/v1/jobs/%s/artifacts" % job_id)["artifacts"]

    def preview(self, job, images):
        body, ctype = _multipart([("job", "job.json", json.dumps(job).encode(), "application/json")] +
                                 [(k, k + ".png", v, "application/octet-stream") for k, v in images.items()])
        _, _, data = self._request("POST", "/v1/preview", body=body, headers={"Content-Type": ctype})
        return data

    def download(self, job_id, folder, names=None, should_stop=lambda: False):
        """Fetches the artifacts (all, or `names`) into `folder` atomically: everything goes
        to a temporary folder beside it, each file's sha256 is checked against the listing,
        and the folder is renamed into place only when complete. -> {name: path}."""
        listing = self.artifacts(job_id)
        parent = os.path.dirname(os.path.abspath(folder))
        os.makedirs(parent, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix="." + os.path.basename(folder) + ".partial-", dir=parent)
        try:
            for a in listing:
                name = a["name"]
                if names is not None and name not in names:
                    continue
                parts = name.split("/")
                if name.startswith("/") or any(p in ("", ".", "..") for p in parts) or "\\" in name:
                    raise ProcbakeError(0, "artifact name %r: refused (not a plain relative name)" % name)
                if should_stop():
                    raise ProcbakeError(0, "download canceled")
                _, _, data = self._request("GET", "/v1/jobs/%s/artifacts/%s" % (job_id, name), timeout=120)
                if hashlib.sha256(data).hexdigest() != a["sha256"]:
                    raise ProcbakeError(0, "artifact %s: sha256 does not match the listing" % name)
                path = os.path.join(tmp, *parts)
                os.makedirs(os.path.dirname(path), exist_ok=True)
                with open(path, "wb") as f:
                    f.write(data)
                    f.flush()
                    os.fsync(f.fileno())
            old = None
            if os.path.exists(folder):
                old = tempfile.mkdtemp(prefix="." + os.path.basename(folder) + ".old-", dir=parent)
                os.rename(folder, os.path.join(old, "x"))
            os.rename(tmp, folder)
            tmp = None
            if old:
                _rmtree(old)
        finally:
            if tmp:
                _rmtree(tmp)
        out = {}
        for root, _, files in os.walk(folder):
            for f in files:
                p = os.path.join(root, f)
                out[os.path.relpath(p, folder).replace(os.sep, "/")] = p
        return out


def _rmtree(path):
    import shutil
    shutil.rmtree(path, ignore_errors=True)
