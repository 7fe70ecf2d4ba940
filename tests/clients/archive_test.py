#!/usr/bin/env python3
"""GET /v1/jobs/{id}/archive over real loopback HTTP: one tar holding every artifact of a
job, each member byte-identical to the listed sha256 (read back with Python's tarfile, an
independent reader), the same bytes on a second request, 404 for an unknown job.
usage: archive_test.py PROCBAKED SOURCE_DIR"""
import hashlib
import io
import json
import os
import sys
import tarfile

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
import common  # noqa: E402

c = common.Checker("archive_test")


def main():
    procbaked = os.path.abspath(sys.argv[1])
    tmp = common.tmpdir("procbake-archive-")
    d = None
    try:
        data = os.path.join(tmp, "data")
        os.makedirs(data)
        d = common.Daemon(procbaked, data, auth=True).start()
        tok = common.TOKENS["alice"]
        job = common.small_job(outputs=["refined", "luts", "height", "normal", "pov"], lut={"size": 64})
        st, _, body = common.submit(d, job, token=tok)
        c.check(st == 202, "job accepted: %s %s" % (st, body))
        j = common.wait_state(d, body["id"], token=tok, timeout=120)
        c.check(j["state"] == "succeeded", "job succeeded: %s" % j["state"])
        st, _, lst = common.request(d, "GET", "/v1/jobs/%s/artifacts" % body["id"], token=tok)
        listed = {a["name"]: a["sha256"] for a in json.loads(lst)["artifacts"]}
        st, hd, tar = common.request(d, "GET", "/v1/jobs/%s/archive" % body["id"], token=tok, timeout=60)
        c.check(st == 200 and len(tar) % 512 == 0, "archive: %s, %d bytes (whole 512-byte blocks)" % (st, len(tar)))
        got = {}
        with tarfile.open(fileobj=io.BytesIO(tar), mode="r:") as t:
            for m in t.getmembers():
                c.check(m.isfile() and m.mode == 0o644, "%s: a plain file, mode 644" % m.name)
                got[m.name] = hashlib.sha256(t.extractfile(m).read()).hexdigest()
        c.check(set(got) == set(listed), "archive members = listed artifacts (%d): %s" %
                (len(listed), sorted(set(got) ^ set(listed))[:5]))
        bad = [n for n in listed if got.get(n) != listed[n]]
        c.check(not bad, "every member's sha256 equals the listed one: %s" % bad[:5])
        st2, _, tar2 = common.request(d, "GET", "/v1/jobs/%s/archive" % body["id"], token=tok, timeout=60)
        c.check(st2 == 200 and tar2 == tar, "a second request gives the same bytes")
        st, _, _ = common.request(d, "GET", "/v1/jobs/jnotthere/archive", token=tok)
        c.check(st == 404, "unknown job: 404 (%s)" % st)
        st, _, _ = common.request(d, "GET", "/v1/jobs/%s/archive" % body["id"], token=common.TOKENS["bob"])
        c.check(st == 404, "another tenant's job: 404 (%s)" % st)
        print("archive: %d members, %d bytes" % (len(got), len(tar)))
    finally:
        common.finish(d, c, tmp)
    c.done()


if __name__ == "__main__":
    main()
