#!/usr/bin/env python3
"""Byte-identity guard: every artifact of a few fixed jobs has the sha256 recorded in
tests/e2e/artifact_hashes.json, so a change that alters bytes shows up here.

Jobs: the bundled sample (scripts/sample/job.json) and tests/e2e/hash_jobs/*.json.
Files whose bytes are not a function of the job alone are left out: report.json (it
holds timings) and renders (POV-Ray stamps a date).

  artifact_hashes_test.py PROCBAKE SOURCE_DIR            check
  artifact_hashes_test.py PROCBAKE SOURCE_DIR --update   rewrite the list (deliberately:
                                                         say why in the commit message)
"""
import hashlib
import json
import os
import subprocess
import sys
import tempfile

SKIP = {"report.json"}


def jobs(src):
    out = {"sample": os.path.join(src, "scripts", "sample", "job.json")}
    d = os.path.join(src, "tests", "e2e", "hash_jobs")
    for name in sorted(os.listdir(d)):
        if name.endswith(".json"):
            out[name[:-5]] = os.path.join(d, name)
    return out


def hashes(cli, job, scratch):
    out_dir = os.path.join(scratch, os.path.basename(job))
    r = subprocess.run([cli, "bake", job, "--out", out_dir, "--threads", "2"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"bake {job} failed ({r.returncode}):\n{r.stderr}")
    result = {}
    for root, _, files in os.walk(out_dir):
        for f in files:
            rel = os.path.relpath(os.path.join(root, f), out_dir)
            if rel in SKIP or f.startswith("verify") and f.endswith(".png"):
                continue
            with open(os.path.join(root, f), "rb") as fh:
                result[rel] = hashlib.sha256(fh.read()).hexdigest()
    return dict(sorted(result.items()))


def main():
    cli, src = sys.argv[1], sys.argv[2]
    update = "--update" in sys.argv[3:]
    path = os.path.join(src, "tests", "e2e", "artifact_hashes.json")
    with tempfile.TemporaryDirectory() as scratch:
        got = {name: hashes(cli, job, scratch) for name, job in jobs(src).items()}
    if update:
        with open(path, "w") as fh:
            json.dump(got, fh, indent=1, sort_keys=True)
            fh.write("\n")
        print(f"wrote {path}")
        return 0
    with open(path) as fh:
        want = json.load(fh)
    passed = failed = 0
    for name in sorted(set(want) | set(got)):
        w, g = want.get(name, {}), got.get(name, {})
        for rel in sorted(set(w) | set(g)):
            if w.get(rel) == g.get(rel):
                passed += 1
                continue
            failed += 1
            what = "missing" if rel not in g else "new" if rel not in w else "changed"
            print(f"FAIL {name}/{rel}: {what} (want {w.get(rel, '-')[:16]}, got {g.get(rel, '-')[:16]})")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
