#!/usr/bin/env python3
"""Issue 13 end to end through the CLI: a LUT bake stands for the direct bake of the same
job (`procbake compare` of their refined.exr stays within the max report.json states, plus
two half-float roundings of the EXRs), on the sample and on a texture generated here; the
default period reports one repeat and no warning; a small period warns (report and CLI).

  period_test.py PROCBAKE SOURCE_DIR
"""
import json, math, os, re, subprocess, sys, tempfile

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "clients"))
import tinypng  # noqa: E402

exe, src = sys.argv[1], os.path.abspath(sys.argv[2])
failed = 0
HALF_LSB = math.ceil(2 * 2.0 ** -11 * 65535) + 1  # two half roundings of values <= 1, and LSB16 rounding


def check(ok, what):
    global failed
    print(("ok   " if ok else "FAIL ") + what)
    failed += 0 if ok else 1


def bake(d, name, job):
    path = os.path.join(d, name + ".json")
    json.dump(job, open(path, "w"))
    p = subprocess.run([exe, "bake", path, "--out", os.path.join(d, name), "--threads", "2"], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(name + ": " + p.stderr)
    return json.load(open(os.path.join(d, name, "report.json"))), p.stderr


with tempfile.TemporaryDirectory() as d:
    gen = os.path.join(d, "gen.png")
    tinypng.write(gen, 80, 50, lambda x, y: (int(127 + 100 * math.sin(x / 7.0)), int(127 + 100 * math.cos(y / 5.0 + x / 11.0)),
                                             (x * y % 17) * 15))
    sample = json.load(open(os.path.join(src, "scripts", "sample", "job.json")))
    sample["texture"] = os.path.join(src, "scripts", "sample", "texture.png")
    sample["outputs"] = ["refined"]
    gen_job = {"texture": gen, "output": {"scale": 4}, "interpolation": {"mode": "fractal"},
               "materials": [{"function": "rock", "coef": 0.7}], "blend": {"mode": "nonuniform"},
               "lut": {"density": 6}, "outputs": ["refined"], "seed": 5}
    for name, job in (("sample", sample), ("generated", gen_job)):
        rl, _ = bake(d, name + "_lut", job)
        dj = dict(job)
        del dj["lut"]
        bake(d, name + "_direct", dj)
        stated = [e for e in rl["lut_errors"] if e["name"] == "bake"][0]["max"]
        p = subprocess.run([exe, "compare", os.path.join(d, name + "_lut", "refined.exr"),
                            os.path.join(d, name + "_direct", "refined.exr"), "--tolerance", "65535"],
                           capture_output=True, text=True)
        got = int(re.search(r"max (\d+) LSB16", p.stdout + p.stderr).group(1))
        bound = math.ceil(stated * 65535) + HALF_LSB
        check(got <= bound, "%s: compare LUT vs direct max %d LSB16 <= report's %.5g (%d LSB16 with half rounding)"
              % (name, got, stated, bound))
        check(stated > 0, name + ": the LUT bake differs from the direct bake (tiles really sampled)")
        per = rl["plan"]["period"]
        check(max(per["repeats"]) <= 1 and "warning" not in per, name + ": default period repeats %s (at most once), no warning" % per["repeats"])

    rs, err = bake(d, "small", {"texture": gen, "output": {"scale": 4}, "period": 16,
                                "materials": [{"function": "rock", "coef": 0.9}], "outputs": ["refined"]})
    per = rs["plan"]["period"]
    check("warning" in per and "warning:" in err and per["repeats"] == [5, 3.125] and per["output_pixels"] == [64, 64],
          "period 16: report and CLI warn, repeats %s, period %s output pixels" % (per["repeats"], per["output_pixels"]))

print("%d failed" % failed)
sys.exit(1 if failed else 0)
