#!/usr/bin/env python3
"""Where the time goes (issue 17, item 1): the sample job at 2048², direct (exact and
precision fast) and with LUT tiles, and the Blender-equivalent job (bench/peers.py), one
thread, profiled with Linux perf, into a section of docs/performance.md.

  bench/profile.py --build BUILD [--out docs/performance.md] [--size 2048] [--work DIR]

The profiler is `perf record -e cpu-clock` with DWARF call graphs: a software event that
samples the process's own CPU time (this VM exposes no hardware counters, and valgrind
cannot run the binary: libhwy executes RDTSCP at load and the kernels use AVX-512), so
the shares below are of CPU time, not wall time, and a loaded machine moves them little.
Each sample is charged to the first stage marker found walking its call chain from the
leaf (STAGES) and to its leaf function. The section replaces the text between the
PROFILE_BEGIN and PROFILE_END markers of --out, or is inserted before "## What the engine
does for speed" (bench/performance_notes.md), so bench/peers.py can run first.
"""
import argparse
import collections
import copy
import datetime
import json
import os
import shutil
import subprocess
import sys
import tempfile

from peers import blender_equivalent_job  # noqa: E402 (bench/, beside this script)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLE = os.path.join(ROOT, "scripts", "sample")
BEGIN, END = "<!-- PROFILE_BEGIN (bench/profile.py) -->", "<!-- PROFILE_END -->"
HZ = 999

# (stage, substrings of a frame's symbol); the first frame from the leaf that matches one
# decides. Order matters only where one stage calls another's functions.
STAGES = [
    ("LUT tiles (build)", ("functions_stage",)),
    ("LUT error", ("lut_error_stage",)),
    ("accuracy estimate", ("estimate_against", "estimate_error")),
    ("bake: refine rows", ("refine_stage",)),
    ("bake: normal map", ("normal_map",)),
    ("plan", ("plan_stage", "make_plan")),
    ("read inputs", ("read_job_inputs",)),
    # OpenEXR compresses its ZIP blocks on its own pool threads (frames mostly unresolved
    # there, but zlib's compress2 and Imf's names show).
    ("write (EXR, PNG, report)", ("ArtifactStream", "ImageStreamWriter", "write_run_artifacts", "finish_run",
                                  "sha256_file", "compress2", "Imf_3_1::")),
    ("process start (dynamic linking)", ("_dl_start", "_dl_init", "_dl_start_user", "_dl_fixup", "_dl_runtime")),
]


def stage_of(frames):
    for sym in frames:
        for name, keys in STAGES:
            if any(k in sym for k in keys):
                return name
    return "other (bake setup, zeroing the output, exit)"


def parse_script(text):
    """perf script output → list of (frames leaf first) per sample."""
    samples, frames, in_sample = [], [], False
    for line in text.splitlines():
        if not line.strip():
            if in_sample:
                samples.append(frames)
            frames, in_sample = [], False
            continue
        if not line.startswith((" ", "\t")):
            in_sample = True  # the sample's header line
            continue
        parts = line.strip().split(None, 1)
        if len(parts) == 2:
            # Kernel frames (page faults, syscalls) are marked so the leaf can say so.
            frames.append(("[kernel] " if parts[0].startswith("ffffffff") else "") + parts[1])
    if in_sample:
        samples.append(frames)
    return samples


def short(sym):
    s = sym.replace("procbake::", "").replace("(anonymous namespace)::", "")
    s = s.replace(" (inlined)", "").replace("[kernel] ", "")
    if "(" in s and not s.startswith("("):
        s = s.split("(", 1)[0]
    return s if len(s) < 70 else s[:67] + "..."


def leaf(frames):
    """The innermost procbake function of the chain, inlined ones included (so the vector
    noise's fade, grad and split show apart; intrinsics and Highway ops are skipped), else
    the innermost named frame (libc, zlib, the kernel)."""
    kernel = bool(frames) and frames[0].startswith("[kernel] ")
    for f in frames:
        if "procbake::" in f:
            return ("kernel (page faults, syscalls) under " if kernel else "") + short(f)
    for f in frames:
        if not f.startswith("[unknown]"):
            return short(f)
    return "[unknown]"


class Profiler:
    def __init__(self, a):
        self.a = a
        try:
            with open("/proc/loadavg") as f:
                self.load = ", ".join(f.read().split()[:3])
        except OSError:
            self.load = "unknown"
        self.cli = os.path.join(os.path.abspath(a.build), "clients", "cli", "procbake")
        self.work = a.work or tempfile.mkdtemp(prefix="procbake-profile-")
        os.makedirs(self.work, exist_ok=True)
        for f in ("texture.png", "height.png", "labels.png"):
            shutil.copy(os.path.join(SAMPLE, f), os.path.join(self.work, f))
        with open(os.path.join(SAMPLE, "job.json")) as f:
            self.sample = json.load(f)

    def job(self, name, lut, precision, base=None):
        j = copy.deepcopy(base or self.sample)
        j["output"] = {"width": self.a.size, "height": self.a.size}
        if not lut:
            j.pop("lut", None)
            j["outputs"] = [o for o in j.get("outputs", []) if o != "luts"]
        j["precision"] = precision
        path = os.path.join(self.work, name + ".json")
        with open(path, "w") as f:
            json.dump(j, f)
        return path

    def profile(self, title, name, lut, precision, base=None):
        job = self.job(name, lut, precision, base)
        out = os.path.join(self.work, "out-" + name)
        data = os.path.join(self.work, name + ".perf")
        cmd = ["perf", "record", "-q", "-e", "cpu-clock", "-F", str(HZ), "--call-graph", "dwarf,16384", "-o", data,
               "--", self.cli, "bake", job, "--out", out, "--threads", "1", "--strip-pixels", "0"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        script = subprocess.run(["perf", "script", "-i", data, "-F", "comm,tid,ip,sym", "--inline"], check=True,
                                capture_output=True, text=True).stdout
        with open(os.path.join(out, "report.json")) as f:
            report = json.load(f)
        os.remove(data)
        return {"name": title, "samples": parse_script(script), "report": report}

    def section(self, runs):
        px = self.a.size * self.a.size
        md = [BEGIN, "## Where the time goes (profile)", "",
              "`bench/profile.py` (run by `scripts/performance.sh`) on %s: the sample job and the "
              "Blender-equivalent job (bench/peers.py) at %d², one thread, "
              "`--strip-pixels 0`, under `perf record -e cpu-clock -F %d --call-graph dwarf` (CPU-time samples; "
              "this VM has no hardware counters and valgrind cannot run the binary, see the script). Shares are of "
              "the process's CPU time; ms are samples / %d Hz. Load average (1, 5, 15 min) when it began: %s (other "
              "load stretches wall time, hardly CPU-time shares)." % (
                  datetime.date.today().isoformat(), self.a.size, HZ, HZ, self.load), ""]
        # Per stage.
        names = [r["name"] for r in runs]
        per = {}
        for r in runs:
            c = collections.Counter(stage_of(fr) for fr in r["samples"])
            per[r["name"]] = (c, len(r["samples"]))
        stages = [s for s, _ in STAGES] + ["other (bake setup, zeroing the output, exit)"]
        md += ["### Per stage (CPU ms, share of the process)", "",
               "| stage | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        for s in stages:
            if not any(per[n][0][s] for n in names):
                continue
            md.append("| %s | " % s + " | ".join(
                "%.0f ms (%.0f%%)" % (per[n][0][s] * 1e3 / HZ, 100.0 * per[n][0][s] / max(1, per[n][1])) for n in names)
                + " |")
        md.append("| **total** | " + " | ".join("%.0f ms" % (per[n][1] * 1e3 / HZ) for n in names) + " |")
        md.append("| refine rows, CPU ns per output pixel | " + " | ".join(
            "%.0f" % (per[n][0]["bake: refine rows"] / HZ * 1e9 / px) for n in names) + " |")
        md.append("| report.json stage refine (wall, loaded machine) | " + " | ".join(
            "%.2f s" % next((s["seconds"] for s in r["report"].get("stages", []) if s["name"] == "refine"), 0.0)
            for r in runs) + " |")
        md.append("")
        # Per function inside the bake's row loop (inlined frames resolved).
        md += ["### Per function inside the refine rows (self time, share of that stage)", "",
               "The leaf function of each sample whose chain passes `refine_stage`, with inlined callees "
               "resolved (so `perlin2v_periodic` is the exact vector noise inside `FractalBatch`).", ""]
        for r in runs:
            c = collections.Counter()
            for fr in r["samples"]:
                if stage_of(fr) == "bake: refine rows":
                    c[leaf(fr)] += 1
            total = sum(c.values())
            md += ["**%s** (%d samples in the refine rows):" % (r["name"], total), "",
                   "| function | share | CPU ns per pixel |", "|---|---|---|"]
            for fn, k in c.most_common(self.a.top):
                md.append("| `%s` | %.1f%% | %.0f |" % (fn, 100.0 * k / max(1, total), k / HZ * 1e9 / px))
            md.append("")
        md += [END]
        return md


def splice(path, section):
    text = open(path).read() if os.path.exists(path) else ""
    block = "\n".join(section) + "\n"
    if BEGIN in text and END in text:
        a, b = text.index(BEGIN), text.index(END) + len(END) + 1
        text = text[:a] + block + text[b:]
    elif "## What the engine does for speed" in text:
        i = text.index("## What the engine does for speed")
        text = text[:i] + block + "\n" + text[i:]
    else:
        text += "\n" + block
    with open(path, "w") as f:
        f.write(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "performance.md"))
    ap.add_argument("--work", default=None)
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--top", type=int, default=14)
    a = ap.parse_args()
    if shutil.which("perf") is None:
        print("profile: perf is not installed (scripts/deps.sh installs linux-perf)", file=sys.stderr)
        return 1
    p = Profiler(a)
    blender = blender_equivalent_job(a.size)
    runs = [p.profile("direct, exact", "direct", False, "exact"), p.profile("direct, fast", "fast", False, "fast"),
            p.profile("LUT tiles", "lut", True, "exact"),
            p.profile("Blender-equivalent, exact", "blender", False, "exact", blender),
            p.profile("Blender-equivalent, fast", "blender_fast", False, "fast", blender)]
    section = p.section(runs)
    splice(a.out, section)
    print("\n".join(section))
    if a.work is None:
        shutil.rmtree(p.work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
