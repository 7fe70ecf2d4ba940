"""End-to-end checks of the `procbake` CLI on the bundled sample:
bit-identical artifacts for 1, 2 and 8 threads; report.json lists every artifact with
the right sha256; exit codes and messages for bad input; explain and eval.
usage: cli_test.py PROCBAKE_BINARY SOURCE_DIR"""
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "service"))
from common import Checker  # noqa: E402

checker = Checker("cli_e2e")
check = checker.check


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def main():
    exe, src = sys.argv[1], sys.argv[2]
    job = os.path.join(src, "scripts", "sample", "job.json")
    tmp = tempfile.mkdtemp(prefix="procbake-cli-")
    try:
        digests = {}
        for threads in (1, 2, 8):
            out = os.path.join(tmp, f"t{threads}")
            r = subprocess.run([exe, "bake", job, "--out", out, "--threads", str(threads)],
                               capture_output=True, text=True, timeout=300)
            check(r.returncode == 0, f"bake --threads {threads} exit {r.returncode}: {r.stderr}")
            with open(os.path.join(out, "report.json")) as f:
                report = json.load(f)
            names = {a["name"] for a in report["artifacts"]}
            for want in ("refined.exr", "refined.png", "normal.png",
                         "luts/lut_r.png", "luts/offsets.png", "luts/lut_f2.png"):
                check(want in names, f"artifact {want} missing (threads {threads})")
            for a in report["artifacts"]:
                p = os.path.join(out, a["name"])
                check(os.path.getsize(p) == a["bytes"], f"{a['name']} size differs from report")
                check(sha256(p) == a["sha256"], f"{a['name']} sha256 differs from report")
            digests[threads] = {a["name"]: a["sha256"] for a in report["artifacts"]}
            check(not [n for n in os.listdir(out) if ".tmp-" in n], "temporary files left behind")
            check(report["plan"]["evaluation"] == "lut", "sample job should bake with LUTs")
            check(all(m["evaluations"] > 0 for m in report["evaluations"]["materials"]),
                  "every sample material is used and evaluated")
            check(report["job"]["texture"] == "texture.png", "report must not reveal folders")
        check(digests[1] == digests[2] == digests[8], "artifacts differ between thread counts")

        # bench bake: the strips `bake` bakes (the same evaluations as t1's report), timed,
        # and no artifact written anywhere.
        bench_dir = os.path.join(tmp, "bench")
        os.makedirs(bench_dir)
        bj = os.path.join(bench_dir, "bench.json")
        r = subprocess.run([exe, "bench", "bake", job, "--threads", "2", "--runs", "2", "--json", bj],
                           capture_output=True, text=True, timeout=300, cwd=bench_dir)
        check(r.returncode == 0, f"bench bake exit {r.returncode}: {r.stderr}")
        check(os.listdir(bench_dir) == ["bench.json"], f"bench bake wrote files: {os.listdir(bench_dir)}")
        with open(os.path.join(tmp, "t1", "report.json")) as f:
            ev = json.load(f)["evaluations"]
        with open(bj) as f:
            runs = json.load(f)["runs"]
        check(len(runs) == 2 and r.stdout.count("bake stages") == 2, f"bench bake runs: {r.stdout!r}")
        for run in runs:
            got = run["evaluations"]
            check(all(got[k] == ev[k] for k in ("samples", "f2", "r", "lut_samples")),
                  f"bench bake evaluated {got}, bake {ev}")
            check("refine" in run["stages"] and "write" not in run["stages"], f"bench bake stages {run['stages']}")
            check(abs(run["bake_stages_seconds"] - sum(v for k, v in run["stages"].items() if k != "plan")) < 1e-9,
                  "bake stages must be the sum of the stages but plan")
        r = subprocess.run([exe, "bench", "bake", job, "--runs", "0"], capture_output=True, text=True)
        check(r.returncode == 2 and '--runs "0": must be an integer in [1, 100]' in r.stderr, f"--runs 0: {r.stderr!r}")

        # Bad input: exit code 2 and a message naming the field, value and allowed values.
        bad = os.path.join(tmp, "bad.json")
        cases = [
            ({"texture": "texture.png", "interpolation": {"mode": "cubic"}},
             'interpolation.mode "cubic": must be one of nearest, bilinear, fractal'),
            ({"texture": "texture.png", "lut": {"size": 9000}}, "lut.size 9000: must be in [1, 8192]"),
            ({"texture": "texture.png", "lut": {"period": 4}}, 'lut.period 4: removed: the period belongs to the functions now'),
            ({"texture": "texture.png", "colour": 1}, "colour: unknown key"),
            ({"texture": "missing.png"}, "texture"),
        ]
        shutil.copy(os.path.join(src, "scripts", "sample", "texture.png"), os.path.join(tmp, "texture.png"))
        for doc, want in cases:
            with open(bad, "w") as f:
                json.dump(doc, f)
            r = subprocess.run([exe, "bake", bad, "--out", os.path.join(tmp, "bad")], capture_output=True, text=True)
            check(r.returncode == 2, f"bad job {doc}: exit {r.returncode}, want 2")
            check(want in r.stderr, f"bad job {doc}: message {r.stderr!r} lacks {want!r}")
        with open(bad, "w") as f:
            f.write('{"texture": "texture.png", "lut": {"period": 1e999}}')
        r = subprocess.run([exe, "bake", bad, "--out", os.path.join(tmp, "bad")], capture_output=True, text=True)
        check(r.returncode == 2 and "lut.period 1e999: must be a finite number" in r.stderr, f"1e999: {r.stderr!r}")

        r = subprocess.run([exe, "explain", job], capture_output=True, text=True)
        check(r.returncode == 0 and "fractal" in r.stdout and "material 0" in r.stdout, f"explain: {r.stdout!r}")
        r = subprocess.run([exe, "eval", "water", "0.3", "0.7"], capture_output=True, text=True)
        check(r.returncode == 0 and 0.0 <= float(r.stdout) <= 1.0, f"eval water: {r.stdout!r}")
        r = subprocess.run([exe, "eval", "fbm", "0.3", "0.7", "--param", "octaves=99"], capture_output=True, text=True)
        check(r.returncode == 2 and "octaves" in r.stderr and "[0, 16]" in r.stderr, f"eval octaves=99: {r.stderr!r}")
        r = subprocess.run([exe, "eval", "cubic", "0", "0"], capture_output=True, text=True)
        check(r.returncode == 2 and "must be one of" in r.stderr, f"eval cubic: {r.stderr!r}")
        r = subprocess.run([exe, "eval", "perlin", "nan", "0"], capture_output=True, text=True)
        check(r.returncode == 2, "eval with NaN coordinate must be refused")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    checker.done()


if __name__ == "__main__":
    sys.exit(main())
