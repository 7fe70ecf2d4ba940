#!/usr/bin/env python3
"""The CLI explains itself (issue 16): --help on stdout with exit 0 for every command,
--version, short usage errors with a pointer to --help, resolved paths in file errors,
the URL in server errors, "did you mean" for mistyped keys, function names and commands,
one size rule for heightfields and label maps (the texture's size), and output.width/
height refused when they change the aspect ratio unless output.stretch is true.
usage: cli_ux_test.py PROCBAKE_BINARY SOURCE_DIR"""
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import zlib

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "service"))
from common import Checker, png_file  # noqa: E402

checker = Checker("cli_ux")
check = checker.check


def png_gray(w, h):
    raw = b"".join(b"\x00" + bytes((x * 7 + y * 3) % 256 for x in range(w)) for y in range(h))
    return png_file(w, h, zlib.compress(raw), color_type=0)


def main():
    exe, src = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    tmp = tempfile.mkdtemp(prefix="procbake-cliux-")

    def run(*args, cwd=None, stdin=None):
        return subprocess.run([exe, *args], capture_output=True, text=True, timeout=120, cwd=cwd, input=stdin)

    try:
        # --help: stdout, exit 0, the command's own usage line, for every command.
        for cmd in ("bake", "bake-tile", "eval", "explain", "submit", "status", "fetch", "cancel", "batch",
                    "compare", "bench"):
            r = run(cmd, "--help")
            check(r.returncode == 0 and ("procbake " + cmd) in r.stdout and r.stderr == "",
                  f"{cmd} --help: exit {r.returncode}, stdout {r.stdout[:80]!r}, stderr {r.stderr[:80]!r}")
            r = run("help", cmd)
            check(r.returncode == 0 and ("procbake " + cmd) in r.stdout, f"help {cmd}: exit {r.returncode}")
        r = run("--help")
        check(r.returncode == 0 and "procbake bake JOB.json" in r.stdout and "procbake submit" in r.stdout,
              f"--help: full usage on stdout, exit {r.returncode}")
        r = run("--version")
        check(r.returncode == 0 and r.stdout.startswith("procbake ") and r.stdout.split()[1][0].isdigit(),
              f"--version: {r.stdout!r}")

        # Usage errors: one message line plus the pointer, never the whole usage.
        r = run("eval", "fbm", "1", "abc")
        lines = r.stderr.strip().splitlines()
        check(r.returncode == 2 and len(lines) == 2 and 'Y "abc": must be a finite number' in lines[0]
              and "procbake eval --help" in lines[1], f"eval bad number: {r.returncode} {r.stderr!r}")
        r = run("eval", "watr", "1", "2")
        check(r.returncode == 2 and 'did you mean "water"' in r.stderr and len(r.stderr.strip().splitlines()) == 2,
              f"eval mistyped function: {r.stderr!r}")
        r = run("eval", "fbm", "1", "2", "--param", "octavs=3")
        check(r.returncode == 2 and 'did you mean "octaves"' in r.stderr, f"eval mistyped param: {r.stderr!r}")
        r = run("eval", "fbm", "1", "2", "--param", "zzzz=3")
        check(r.returncode == 2 and "did you mean" not in r.stderr and "allowed: octaves" in r.stderr,
              f"eval unrelated param: no guess: {r.stderr!r}")
        r = run("bakee")
        check(r.returncode == 2 and 'did you mean "bake"' in r.stderr, f"unknown command: {r.stderr!r}")
        r = run("bake", "--out")
        check(r.returncode == 2 and "procbake bake --help" in r.stderr and len(r.stderr.strip().splitlines()) == 2,
              f"bake without a job: {r.stderr!r}")

        # Files: the resolved path, from a relative name given in another folder.
        os.makedirs(os.path.join(tmp, "jobs"))
        job = {"texture": "missing.png", "output": {"scale": 2}}
        with open(os.path.join(tmp, "jobs", "j.json"), "w") as f:
            json.dump(job, f)
        want = os.path.join(tmp, "jobs", "missing.png")
        r = run("bake", "jobs/j.json", "--out", "o", cwd=tmp)
        check(r.returncode == 2 and want in r.stderr and "texture" in r.stderr, f"missing texture names {want}: {r.stderr!r}")
        r = run("explain", "jobs/j.json", cwd=tmp)
        check(r.returncode == 2 and want in r.stderr, f"explain missing texture: {r.stderr!r}")
        r = run("bake", "nope/../none.json", "--out", "o", cwd=tmp)
        check(r.returncode == 2 and os.path.join(tmp, "none.json") in r.stderr, f"missing job file resolved: {r.stderr!r}")

        # Keys: a near miss gets a guess, an unrelated key only the list.
        shutil.copy(os.path.join(src, "scripts", "sample", "texture.png"), os.path.join(tmp, "jobs", "t.png"))

        def explain(doc):
            p = os.path.join(tmp, "jobs", "k.json")
            with open(p, "w") as f:
                json.dump(doc, f)
            return run("explain", p)
        r = explain({"texture": "t.png", "output": {"scael": 2}})
        check(r.returncode == 2 and 'output.scael: unknown key; did you mean "scale"?' in r.stderr,
              f"mistyped key: {r.stderr!r}")
        r = explain({"texture": "t.png", "materials": [{"function": "rok", "coef": 0.5}]})
        check(r.returncode == 2 and 'did you mean "rock"' in r.stderr, f"mistyped function in a job: {r.stderr!r}")
        r = explain({"texture": "t.png", "qqqqqqq": 1})
        check(r.returncode == 2 and "did you mean" not in r.stderr, f"unrelated key: no guess: {r.stderr!r}")

        # One rule for heightfields and label maps: the texture's size (64x64), else refused.
        with open(os.path.join(tmp, "jobs", "h65.png"), "wb") as f:
            f.write(png_gray(65, 64))
        with open(os.path.join(tmp, "jobs", "h64.png"), "wb") as f:
            f.write(png_gray(64, 64))
        r = explain({"texture": "t.png", "heightfield": "h65.png"})
        check(r.returncode == 2 and "heightfield: 65x64 must match the texture's size 64x64" in r.stderr,
              f"wrong-size heightfield refused: {r.returncode} {r.stderr!r}")
        r = explain({"texture": "t.png", "heightfield": "h64.png"})
        check(r.returncode == 0, f"same-size heightfield accepted: {r.stderr!r}")
        r = explain({"texture": "t.png", "labels": "h65.png", "materials": [{"label": 0, "function": "rock", "coef": 0.5}]})
        check(r.returncode == 2 and "labels: 65x64 must match the texture's size 64x64" in r.stderr,
              f"wrong-size label map refused: {r.stderr!r}")

        # Aspect ratio: 64x64 → 200x136 refused, kept aspect and stretch: true accepted.
        r = explain({"texture": "t.png", "output": {"width": 200, "height": 136}})
        check(r.returncode == 2 and "aspect ratio" in r.stderr and "output.stretch" in r.stderr and "200x200" in r.stderr,
              f"aspect change refused: {r.stderr!r}")
        r = explain({"texture": "t.png", "output": {"width": 200, "height": 136, "stretch": True}})
        check(r.returncode == 0, f"aspect change with stretch: {r.stderr!r}")
        r = explain({"texture": "t.png", "output": {"width": 200, "height": 200}})
        check(r.returncode == 0, f"kept aspect: {r.stderr!r}")

        # Server errors name the URL (a port nothing listens on).
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        url = "http://127.0.0.1:%d" % port
        r = run("status", "abc", "--server", url)
        check(r.returncode != 0 and url in r.stderr, f"unreachable server named: {r.stderr!r}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    checker.done()


if __name__ == "__main__":
    main()
