#!/usr/bin/env python3
"""Peer benchmarks of issue 6, one after the other in the same run, into docs/performance.md.

  bench/peers.py --build BUILD [--quick] [--out docs/performance.md] [--work DIR] [--big]

Each peer and our engine do the same work; every number is a median of several runs with
its spread (min–max), and every comparison is a ratio measured in this run, because the
2-core machine is shared and absolute timings drift. --quick shrinks every size and runs
each case once: CI uses it to check that the benchmarks still run (never their timings).
Peers that are not installed are reported as skipped.
"""
import argparse
import copy
import datetime
import http.client
import json
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid

import peers_threads
from bench_util import fmt_s, run, stats

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SAMPLE = os.path.join(ROOT, "scripts", "sample")


def blender_equivalent_job(side):
    """bench/blender_bake.py's recipe as a job (also profiled by bench/profile.py)."""
    return {"texture": "texture.png", "colorspace": "srgb", "output": {"width": side, "height": side},
            "interpolation": {"mode": "bilinear", "wrap": "clamp"},
            "materials": [{"function": "fbm", "octaves": 6, "H": 1.0, "lacunarity": 2.0, "scale": 0.25,
                           "coef": 0.5}],
            "blend": {"mode": "nonuniform", "f2": {"function": "fbm", "octaves": 3, "H": 1.0, "scale": 0.0625}},
            "outputs": ["refined"], "seed": 7}


class Bench:
    def __init__(self, args):
        self.a = args
        self.build = os.path.abspath(args.build)
        self.cli = os.path.join(self.build, "clients", "cli", "procbake")
        self.daemon = os.path.join(self.build, "server", "procbaked")
        self.peers_exe = os.path.join(self.build, "bench", "procbake_peers")
        self.ceiling_exe = os.path.join(self.build, "bench", "procbake_threads_ceiling")
        self.work = args.work or tempfile.mkdtemp(prefix="procbake-perf-")
        os.makedirs(self.work, exist_ok=True)
        self.q = args.quick
        self.runs = 1 if self.q else args.runs
        self.md = []
        self.targets = []  # (target, result text)
        for f in ("texture.png", "height.png", "labels.png"):
            shutil.copy(os.path.join(SAMPLE, f), os.path.join(self.work, f))
        with open(os.path.join(SAMPLE, "job.json")) as f:
            self.sample = json.load(f)

    # --- helpers ------------------------------------------------------------------
    def job_file(self, name, job):
        path = os.path.join(self.work, name + ".json")
        with open(path, "w") as f:
            json.dump(job, f, indent=1)
        return path

    def sample_job(self, side, lut=True, outputs=("refined",)):
        j = copy.deepcopy(self.sample)
        j["output"] = {"width": side, "height": side}
        j["outputs"] = list(outputs)
        if not lut:
            j.pop("lut", None)
        return j

    def bake(self, name, job, threads=2, runs=None, extra=()):
        """Bakes `job` with the CLI `runs` times. Returns dict of stats: wall, rss, stages."""
        path = self.job_file(name, job)
        walls, rss, stages = [], [], {}
        for _ in range(runs or self.runs):
            out = os.path.join(self.work, "out_" + name)
            shutil.rmtree(out, ignore_errors=True)
            w, r, _ = run([self.cli, "bake", path, "--out", out, "--threads", str(threads)] + list(extra))
            walls.append(w)
            rss.append(r)
            with open(os.path.join(out, "report.json")) as f:
                rep = json.load(f)
            for s in rep["stages"]:
                stages.setdefault(s["name"], []).append(s["seconds"])
        st = {k: stats(v) for k, v in stages.items()}
        compute = [sum(stages[k][i] for k in stages if k not in ("read", "write", "plan"))
                   for i in range(len(walls))]
        return {"wall": stats(walls), "rss": max(rss), "stages": st, "compute": stats(compute),
                "out": os.path.join(self.work, "out_" + name)}

    def bake_alone(self, name, job, threads=2, runs=None):
        """The bake stages alone: `procbake bench bake` in a fresh process per run (the same
        strips as `procbake bake`, each dropped once baked: no writer thread beside the bake,
        as Blender's bake call has none). Returns dict of stats: compute (wall), cpu (process CPU
        time over the same stages), stages."""
        path = self.job_file(name, job)
        out = os.path.join(self.work, name + ".bench.json")
        compute, cpu, stages = [], [], {}
        for _ in range(runs or self.runs):
            run([self.cli, "bench", "bake", path, "--threads", str(threads), "--runs", "1", "--json", out])
            with open(out) as f:
                r = json.load(f)["runs"][0]
            compute.append(r["bake_stages_seconds"])
            cpu.append(r["bake_stages_cpu_seconds"])
            for k, v in r["stages"].items():
                stages.setdefault(k, []).append(v)
        return {"compute": stats(compute), "cpu": stats(cpu), "stages": {k: stats(v) for k, v in stages.items()}}

    def target(self, name, ok, text, result=None):
        """`result` replaces met/missed where a measurement in the same run shows why."""
        self.targets.append((name, result or ("**met**" if ok else "**missed**"), text))

    # --- 1. noise: libnoise, ours scalar and SIMD, the write floor -------------------
    def noise(self):
        size = 128 if self.q else 2048
        _, _, text = run([self.peers_exe, "--size", str(size), "--runs", str(self.runs)])
        self.md += ["## Noise: 3-D Perlin fBm, 6 octaves, lacunarity 2, persistence 0.5, one thread", "",
                    "`build/bench/procbake_peers --size %d --runs %d` (grid %d², spacing 1/64):" % (size, self.runs, size),
                    ""]
        rows, ratio_best, best_name, floor_ns, lib_ns, best_ns, fast_ns = [], None, "", None, None, None, None
        per_exact_ns, per_fast_ns, inter = None, None, None
        for line in text.splitlines():
            if line.startswith("|"):
                rows.append(line)
                cells = [c.strip() for c in line.strip("|").split("|")]
                if cells[0].startswith("libnoise"):
                    lib_ns = float(cells[1])
                elif cells[0].startswith("floor"):
                    floor_ns = float(cells[1])
                elif cells[0].startswith("procbake") and "periodic" in cells[0]:
                    if "fast float32" in cells[0]:
                        per_fast_ns = float(cells[1])
                    else:
                        per_exact_ns = float(cells[1])
                elif cells[0].startswith("procbake") and "scattered" in cells[0]:
                    pass  # the lane path's row (y varying per point), shown in the table only
                elif cells[0].startswith("procbake") and "fast float32" in cells[0]:
                    fast_ns = float(cells[1])
                elif cells[0].startswith("procbake") and "scalar" not in cells[0] and best_ns is None:
                    best_ns = float(cells[1])
                    best_name = cells[0].split(",")[-1].strip()
            elif line.startswith(("throughput ratio", "best SIMD", "fast float32 ratio", "periodic fbm ratio",
                                  "scattered fast ratio", "interleaved ratio")):
                if line.startswith("interleaved ratio"):
                    # fast Fx, exact Ex, periodic fast Px, periodic exact Qx: the target's figures
                    inter = [float(w.rstrip("x,")) for w in line.split(":", 1)[1].split() if w.rstrip(",").endswith("x")]
                rows.append("")
                rows.append(line)
        self.md += rows + [""]
        ratio_best = lib_ns / best_ns if best_ns else 0
        self.noise_floor_ns = floor_ns
        ratio_fast = lib_ns / fast_ns if fast_ns else 0
        if inter and len(inter) == 4:
            # Ratios of rounds timed back to back (procbake_peers): what load does to one
            # side it does to the other, so the target is judged on these.
            self.target("fBm 6 octaves 3-D one thread ≥ 25× libnoise (interleaved rounds)", max(inter[:2]) >= 25,
                        "precision fast %.1f×, exact %.1f×; periodic (as every job's functions are) fast %.1f×, "
                        "exact %.1f×" % tuple(inter))
        self.target("fBm 6 octaves 3-D one thread ≥ 25× libnoise", max(ratio_best, ratio_fast) >= 25,
                    "precision fast (float32, AVX-512 VBMI): %.1f× (%.1f ns vs libnoise %.1f ns per sample); "
                    "precision exact (double, Perlin's reference bit for bit, %s): %.1f× (%.1f ns); periodic as every "
                    "job's functions are (32 × 32): fast %.1f×, exact %.1f×" % (
                        ratio_fast, fast_ns or 0, lib_ns or 0, best_name, ratio_best, best_ns or 0,
                        lib_ns / per_fast_ns if per_fast_ns else 0, lib_ns / per_exact_ns if per_exact_ns else 0))
        _, _, t2 = run([self.cli, "bench", "noise", "--function", "fbm", "--octaves", "6", "--dims", "3",
                        "--size", str(size), "--threads", "1", "--runs", str(self.runs)])
        _, _, t3 = run([self.cli, "bench", "noise", "--function", "fbm", "--octaves", "6", "--dims", "3",
                        "--size", str(size), "--threads", "1", "--runs", str(self.runs), "--simd", "off"])
        _, _, t4 = run([self.cli, "bench", "noise", "--function", "fbm", "--octaves", "6", "--dims", "3",
                        "--size", str(size), "--threads", "1", "--runs", str(self.runs), "--precision", "fast"])
        self.md += ["`procbake bench noise --function fbm --octaves 6 --dims 3 --size %d --threads 1` "
                    "(then `--simd off` for the scalar reference and `--precision fast`):" % size, "", "```",
                    t2.strip(), t3.strip(), t4.strip(), "```", ""]

    # --- 2. Blender: equivalent material, Cycles EMIT bake --------------------------
    def peer_job(self, side):
        return blender_equivalent_job(side)

    def blender(self):
        self.md += ["## Blender 3.4.1 (headless Cycles, CPU): texture × Musgrave fBm × Noise", ""]
        exe = shutil.which("blender")
        side = 64 if self.q else 2048
        big = 128 if self.q else 8192
        if not exe:
            self.md += ["skipped: `blender` is not installed (scripts/deps.sh test installs it)", ""]
            self.target("sample job at 8192² ≥ 30× Blender (direct), ≥ 200× (LUT)", False, "not measured: no blender")
            return
        script = os.path.join(ROOT, "bench", "blender_bake.py")
        bake_s, total_s = [], []
        for _ in range(self.runs):
            w, rss, text = run([exe, "-b", "--factory-startup", "-P", script, "--",
                                os.path.join(self.work, "texture.png"), str(side), os.path.join(self.work, "blender.png"), "2"])
            for line in text.splitlines():
                if line.startswith("blender_bake_seconds"):
                    bake_s.append(float(line.split()[1]))
            total_s.append(w)
        b = stats(bake_s)
        bt = stats(total_s)
        # End to end: `procbake bake` (read, bake with the writer's threads beside it, write).
        ours_run = self.bake("peer_blender", self.peer_job(side))
        # Bake stages: alone (bench bake), as Blender's bake call has no writer beside it.
        ours = self.bake_alone("peer_blender_alone", self.peer_job(side))
        # Cycles evaluates its noise in float32: the fast job is the like-for-like comparison.
        pj = self.peer_job(side)
        pj["precision"] = "fast"
        ours_fast = self.bake_alone("peer_blender_fast", pj)
        px = side * side
        bl_pps = px / b["median"]
        ours_pps = px / ours["compute"]["median"]
        big_runs = 1 if big > 4096 else None
        sd = self.bake_alone("sample_direct_%d" % big, self.sample_job(big, lut=False), runs=big_runs)
        sl = self.bake_alone("sample_lut_%d" % big, self.sample_job(big, lut=True), runs=big_runs)
        fj = self.sample_job(big, lut=False)
        fj["precision"] = "fast"
        sf = self.bake_alone("sample_fast_%d" % big, fj, runs=big_runs)
        bpx = big * big
        d_pps, l_pps = bpx / sd["compute"]["median"], bpx / sl["compute"]["median"]
        f_pps = bpx / sf["compute"]["median"]
        self.md += [
            "Blender: `bench/blender_bake.py` (plane, UV image texture, Musgrave fBm detail 5, Noise texture, "
            "Emission, EMIT bake, 1 sample, 2 threads) to %d². procbake: the same recipe as a job "
            "(bilinear texture, fbm material 6 octaves coef 0.5, non-uniform blend with an fbm f2), "
            "Bake stages: `procbake bench bake --threads 2` (a fresh process per run: the strips `procbake bake` "
            "bakes, each dropped once baked, so no writer thread runs beside the bake, as none runs beside "
            "Blender's bake call); end to end: `procbake bake --threads 2`, whose EXR and PNG writers run beside "
            "the bake on the same 2 cores (its stages are in the row below)." % side, "",
            "| work | time | pixels/s | ours/theirs |", "|---|---|---|---|",
            "| Blender EMIT bake call, %d² | %s | %.3g | |" % (side, fmt_s(b), bl_pps),
            "| Blender process end to end (start, bake, save PNG) | %s | %.3g | |" % (fmt_s(bt), px / bt["median"]),
            "| procbake, equivalent job, %d², bake stages | %s | %.3g | **%.1f×** |" % (side, fmt_s(ours["compute"]), ours_pps, ours_pps / bl_pps),
            "| procbake, equivalent job, %d², precision fast (float32, as Cycles), bake stages | %s | %.3g | **%.1f×** |" % (
                side, fmt_s(ours_fast["compute"]), px / ours_fast["compute"]["median"],
                px / ours_fast["compute"]["median"] / bl_pps),
            "| procbake, equivalent job, %d², bake stages inside `procbake bake` (writers beside them) | %s | %.3g | %.1f× |" % (
                side, fmt_s(ours_run["compute"]), px / ours_run["compute"]["median"],
                px / ours_run["compute"]["median"] / bl_pps),
            "| procbake, equivalent job, %d², end to end (read, bake, write EXR+PNG16) | %s | %.3g | %.1f× |" % (
                side, fmt_s(ours_run["wall"]), px / ours_run["wall"]["median"],
                (px / ours_run["wall"]["median"]) / (px / bt["median"])),
            "| procbake sample job (4 materials, fractal interpolation), %d², direct, bake stages alone | %s | %.3g | **%.1f×** |" % (
                big, fmt_s(sd["compute"]), d_pps, d_pps / bl_pps),
            "| procbake sample job, %d², direct, precision fast, bake stages alone | %s | %.3g | **%.1f×** |" % (
                big, fmt_s(sf["compute"]), f_pps, f_pps / bl_pps),
            "| procbake sample job, %d², LUT tiles (512², L = 8), bake stages alone | %s | %.3g | **%.1f×** |" % (
                big, fmt_s(sl["compute"]), l_pps, l_pps / bl_pps),
            ""]
        self.end_to_end_floor(side, bt, ours)
        self.target("sample job at %d² direct ≥ 30× Blender's bake throughput" % big, max(d_pps, f_pps) / bl_pps >= 30,
                    "%.1f× exact, %.1f× precision fast (%.3g and %.3g vs %.3g pixels/s)" % (
                        d_pps / bl_pps, f_pps / bl_pps, d_pps, f_pps, bl_pps))
        self.target("sample job at %d² with LUTs ≥ 200× Blender" % big, l_pps / bl_pps >= 200,
                    "%.1f× (%.3g pixels/s)" % (l_pps / bl_pps, l_pps))

    def end_to_end_floor(self, side, blender_total, ours):
        """What `procbake bake` of the Blender-equivalent job cannot go below on this machine:
        the process start, and the writing, whose bytes are artifacts (fixed compression
        levels): the 16-bit PNG is one zlib stream (one thread), the EXR's ZIP blocks run on
        OpenEXR's pool. Measured here: `procbake --version` (start and exit), and the
        writer's busy time of bakes asking for one format each (report.json "streaming")."""
        starts = [run([self.cli, "--version"])[0] for _ in range(max(3, self.runs))]
        libs = len([l for l in run(["ldd", self.cli])[2].splitlines() if "=>" in l])
        busy = {}
        for fmt in ("png", "exr"):
            j = self.peer_job(side)
            j["output"]["formats"] = [fmt]
            vals = []
            for _ in range(self.runs):
                r = self.bake("peer_floor_" + fmt, j, runs=1)
                with open(os.path.join(r["out"], "report.json")) as f:
                    vals.append(json.load(f)["streaming"]["writer_busy_seconds"])
            busy[fmt] = stats(vals)
        start = stats(starts)
        bake_cpu = ours["cpu"]["median"]  # process CPU time over the bake stages alone, 2 threads
        png, exr = busy["png"]["median"], busy["exr"]["median"]
        floor = start["median"] + max(png, (bake_cpu + png + exr) / 2)
        budget = blender_total["median"] / 10
        self.md += [
            "What end to end cannot go below here (issue 17's ≥ 10× asks for ≤ %.3f s): the process start, and "
            "the writing, whose bytes are artifacts (their compression levels stay): the 16-bit PNG is one zlib "
            "stream, so one thread; the EXR's ZIP blocks run on OpenEXR's pool. Floor = start + max(PNG, "
            "(bake CPU + PNG + EXR) / 2 cores), every overlap assumed perfect." % budget, "",
            "| part | time |", "|---|---|",
            "| process start and exit (`procbake --version`: %d shared libraries, most of them OpenImageIO's "
            "dependencies, bound at load) | %s |" % (libs, fmt_s(start)),
            "| 16-bit PNG, written alone (writer busy, `output.formats` [\"png\"]) | %s |" % fmt_s(busy["png"]),
            "| EXR half, written alone (writer busy, [\"exr\"]) | %s |" % fmt_s(busy["exr"]),
            "| bake stages, CPU (process CPU time over them, alone on 2 threads) | %.3f s |" % bake_cpu,
            "| **floor of end to end** | **%.3f s**: at most %.1f× Blender's end to end |" % (
                floor, blender_total["median"] / floor),
            ""]

    # --- 3. POV-Ray: our verify.pov at 2048² against our bake of the same job ---------
    def povray(self):
        self.md += ["## POV-Ray 3.7: the job's own verify.pov", ""]
        exe = shutil.which("povray")
        side = 128 if self.q else 2048
        if not exe:
            self.md += ["skipped: `povray` is not installed", ""]
            return
        job = self.sample_job(side, lut=True, outputs=("refined", "pov"))
        ours = self.bake("pov_job", job)
        pov_dir = os.path.join(ours["out"], "pov")
        env = dict(os.environ, LC_ALL="C")
        walls = []
        for _ in range(1 if side > 1024 else self.runs):
            w, _, _ = run([exe, "verify.ini"], cwd=pov_dir, env=env)
            walls.append(w)
        p = stats(walls)
        ours_only = self.bake("pov_job_refined", self.sample_job(side, lut=True))
        self.md += [
            "Sample job at %d² with its LUTs; POV-Ray renders `pov/verify.pov` with the emitted `verify.ini` "
            "(`+WT2`, no antialiasing, SPEC §8); procbake bakes the same job (refined output only), 2 threads." % side, "",
            "| work | time | ours/theirs (throughput) |", "|---|---|---|",
            "| povray verify.ini, %d² | %s | |" % (side, fmt_s(p)),
            "| procbake bake, end to end | %s | **%.1f×** |" % (fmt_s(ours_only["wall"]), p["median"] / ours_only["wall"]["median"]),
            "| procbake bake stages (LUT build + refine) | %s | %.1f× |" % (fmt_s(ours_only["compute"]), p["median"] / ours_only["compute"]["median"]),
            ""]

    # --- 4. oiiotool --resize (bilinear) at 8x --------------------------------------
    def oiiotool(self):
        self.md += ["## oiiotool --resize (bilinear) at 8×", ""]
        exe = shutil.which("oiiotool")
        src = 32 if self.q else 512
        if not exe:
            self.md += ["skipped: `oiiotool` is not installed", ""]
            return
        tex = os.path.join(self.work, "tex%d.png" % src)
        run([exe, "--pattern", "noise:type=uniform:min=0:max=1", "%dx%d" % (src, src), "3", "-d", "uint8", "-o", tex])
        big = src * 8
        walls = []
        for _ in range(self.runs):
            w, _, _ = run([exe, tex, "--resize:filter=triangle", "%dx%d" % (big, big), "-d", "half",
                           "-o", os.path.join(self.work, "oiio_resized.exr")])
            walls.append(w)
        o = stats(walls)
        job = {"texture": os.path.basename(tex), "colorspace": "srgb", "output": {"scale": 8, "formats": ["exr"]},
               "interpolation": {"mode": "bilinear", "wrap": "clamp"}, "outputs": ["refined"], "seed": 1}
        ours = self.bake("bilinear8", job)
        self.md += [
            "A %d² 8-bit noise texture to %d²: `oiiotool tex.png --resize:filter=triangle %dx%d -d half -o out.exr` "
            "against a procbake job with bilinear interpolation only, `output.formats` [\"exr\"]: the same half EXR." % (src, big, big, big), "",
            "| work | time | ours/theirs (throughput) |", "|---|---|---|",
            "| oiiotool, end to end | %s | |" % fmt_s(o),
            "| procbake, end to end | %s | **%.1f×** |" % (fmt_s(ours["wall"]), o["median"] / ours["wall"]["median"]),
            "| procbake refine stage | %s | |" % fmt_s(ours["stages"]["refine"]),
            "| procbake write stage (EXR half, waited for) | %s | |" % fmt_s(ours["stages"]["write"]),
            ""]

    # --- 5. scaling: time and peak RSS ------------------------------------------------
    def scaling(self):
        sides = [64, 128] if self.q else [1024, 2048, 4096, 8192] + ([16384, 32768] if self.a.big else [])
        self.md += ["## Scaling: the sample job (LUT tiles), 2 threads", "",
                    "run_job bakes ~1 Mpx strips and streams each into the files while the next bakes "
                    "(report.json `streaming`). Formats as `output.formats` resolves them: EXR half + 16-bit PNG "
                    "up to 4096², EXR half alone above; the `+ PNG` rows ask for the PNG too, so the difference is "
                    "what it costs. *write* is the time the bake waited for the writer (the rest of the writing "
                    "overlaps the bake); *writer busy* is the writer threads' own time. *RGBA float image* is what "
                    "holding the output would take.",
                    "", "| output | formats | pixels | end to end | LUTs | refine | write (waited) | writer busy | "
                    "ns/pixel (end to end) | peak RSS | RGBA float image |",
                    "|---|---|---|---|---|---|---|---|---|---|---|"]
        rows = []
        cases = [(side, None) for side in sides]
        if not self.q:
            cases.insert(sides.index(8192) + 1, (8192, ["exr", "png"]))
        for side, formats in cases:
            job = self.sample_job(side, lut=True)
            if formats:
                job["output"]["formats"] = formats
            name = "scale_%d%s" % (side, "_png" if formats else "")
            r = self.bake(name, job, runs=1 if side >= 4096 else None)
            with open(os.path.join(r["out"], "report.json")) as f:
                rep = json.load(f)
            strm = rep.get("streaming", {})
            shutil.rmtree(r["out"], ignore_errors=True)  # 32768² outputs are GiBs
            st = r["stages"]
            buf = side * side * 16
            rows.append((side, formats, r))
            self.md.append("| %d² | %s | %.3g | %.2f s | %.2f s | %.2f s | %.2f s | %.2f s | %.1f | %.0f MiB | %.0f MiB |" % (
                side, " + ".join(strm.get("formats", [])) + (" (asked)" if formats else ""), side * side,
                r["wall"]["median"], st.get("luts", {"median": 0})["median"], st["refine"]["median"],
                st["write"]["median"], strm.get("writer_busy_seconds", 0),
                r["wall"]["median"] / (side * side) * 1e9, r["rss"] / 2**20, buf / 2**20))
        self.md += [""]
        if not self.q:
            s8 = [r for s, f, r in rows if s == 8192 and not f]
            if s8:
                r = s8[0]
                limit = 8192 * 8192 * 16 * 1.25 + 200 * 2**20
                self.target("8192² peaks below its output buffer + 25% + 200 MB", r["rss"] < limit,
                            "peak %.0f MiB, limit %.0f MiB" % (r["rss"] / 2**20, limit / 2**20))
            s32 = [r for s, f, r in rows if s == 32768]
            if s32:
                r = s32[0]
                self.target("32768² half-float EXR streams and peaks below 2 GiB", r["rss"] < 2 * 2**30,
                            "peak %.0f MiB, %.0f s end to end (streamed strips; the RGBA float image would be "
                            "16 GiB)" % (r["rss"] / 2**20, r["wall"]["median"]))
            else:
                self.target("32768² half-float EXR streams and peaks below 2 GiB", False,
                            "not run in this invocation (scripts/performance.sh --big runs it)")
        if hasattr(self, "noise_floor_ns") and rows:
            side, _, r = [x for x in rows if not x[1]][-1]
            ns = r["stages"]["refine"]["median"] / (side * side) * 1e9
            self.md += ["Refine stage at %d²: %.1f ns/pixel on 2 threads = %.0f× the write floor (%.2f ns per RGBA float pixel, "
                        "one thread)." % (side, ns, ns / self.noise_floor_ns, self.noise_floor_ns), ""]

    # --- 6. threads (bench/peers_threads.py) ---------------------------------------------
    def threads(self):
        peers_threads.threads(self)

    # --- 7. preview latency -------------------------------------------------------------
    def _daemon(self):
        """Starts procbaked on 127.0.0.1 (fresh data dir); returns (process, port)."""
        data = os.path.join(self.work, "daemon")
        shutil.rmtree(data, ignore_errors=True)
        os.makedirs(data)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        log = open(os.path.join(self.work, "procbaked.log"), "wb")
        proc = subprocess.Popen([self.daemon, "--listen", "127.0.0.1:%d" % port, "--data", data,
                                 "--insecure-no-auth", "--max-previews", "4"], stdout=log, stderr=log)
        deadline = time.time() + 20
        while True:
            try:
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=1)
                c.request("GET", "/healthz")
                if c.getresponse().status == 200:
                    return proc, port
            except OSError:
                pass
            if time.time() > deadline or proc.poll() is not None:
                proc.kill()
                raise RuntimeError("procbaked did not start")
            time.sleep(0.1)

    @staticmethod
    def _multipart(job, texture):
        boundary = "pb" + uuid.uuid4().hex
        body = b""
        for name, fn, blob, ct in (("job", "job.json", json.dumps(job).encode(), "application/json"),
                                   ("texture", "texture.png", texture, "image/png")):
            body += b"--" + boundary.encode() + b"\r\n"
            body += ('Content-Disposition: form-data; name="%s"; filename="%s"\r\n' % (name, fn)).encode()
            body += ("Content-Type: %s\r\n\r\n" % ct).encode() + blob + b"\r\n"
        body += b"--" + boundary.encode() + b"--\r\n"
        return body, {"Content-Type": "multipart/form-data; boundary=" + boundary}

    @staticmethod
    def _cpu_s(pid):
        """utime + stime of a process (every thread), seconds."""
        with open("/proc/%d/stat" % pid) as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def _preview_round(self, proc, port, bodies, clients):
        """`clients` threads post their share of `bodies` (fresh connection each). Returns
        sorted latencies, wall span and the daemon's CPU seconds over the round."""
        lat, errors = [], []
        lock = threading.Lock()

        def client(mine):
            for body, headers in mine:
                t0 = time.perf_counter()
                c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
                c.request("POST", "/v1/preview", body=body, headers=headers)
                r = c.getresponse()
                payload = r.read()
                dt = time.perf_counter() - t0
                c.close()
                with lock:
                    (lat if r.status == 200 and payload[:4] == b"\x89PNG" else errors).append(
                        dt if r.status == 200 else r.status)

        ts = [threading.Thread(target=client, args=(bodies[k::clients],)) for k in range(clients)]
        cpu0, t0 = self._cpu_s(proc.pid), time.perf_counter()
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        span, cpu = time.perf_counter() - t0, self._cpu_s(proc.pid) - cpu0
        if errors or not lat:
            raise RuntimeError("preview errors: %s" % errors)
        return sorted(lat), span, cpu

    def preview(self):
        """4 clients post previews of the sample job (LUT). "slider moves": every request
        changes one material coef or the blend's f2 H to a value no other request uses, as
        a tuning page does (inputs and tiles unchanged, nothing repeats exactly);
        "identical": the same request every time, which the daemon's response cache answers
        after the first (preview-response-cache-mb; no bake, no encode). CPU ms per preview =
        the daemon's CPU time over the round / requests, which load on the machine changes
        less than latency."""
        self.md += ["## POST /v1/preview, 512², 4 clients", ""]
        side = 128 if self.q else 512
        per_client = 3 if self.q else 25
        clients = 4
        base = self.sample_job(side, lut=True)
        base["texture"] = "texture.png"  # LUT tiles are 2-D: the sample has no heightfield (SPEC §5)
        with open(os.path.join(self.work, "texture.png"), "rb") as f:
            texture = f.read()
        n = clients * per_client

        def moved(k):  # request k: a value of one slider no other request has
            j = copy.deepcopy(base)
            x = 0.2 + 0.6 * (k + 0.5) / n
            if k % 5 == 4:
                j["blend"]["f2"]["H"] = round(0.5 + x, 6)
            else:
                j["materials"][k % 4]["coef"] = round(x, 6)
            return j

        rounds = [("slider moves (every request different)", [self._multipart(moved(k), texture) for k in range(n)]),
                  ("identical requests", [self._multipart(base, texture)] * n)]
        proc, port = self._daemon()
        rows = []

        def memo_counts():  # the value memo's function look-ups so far (/metrics)
            c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
            c.request("GET", "/metrics")
            text = c.getresponse().read().decode()
            c.close()
            got = {l.split("} ")[0]: int(l.split("} ")[1]) for l in text.splitlines()
                   if l.startswith("procbake_preview_value_cache_total{")}
            return [got.get('procbake_preview_value_cache_total{result="%s"' % r, 0) for r in ("hit", "miss")]

        try:
            self._preview_round(proc, port, [self._multipart(base, texture)], 1)  # warm-up: tiles built once
            for name, bodies in rounds:
                m0 = memo_counts()
                lat, span, cpu = self._preview_round(proc, port, bodies, clients)
                m1 = memo_counts()
                p50 = lat[len(lat) // 2]
                p99 = lat[min(len(lat) - 1, int(round(0.99 * (len(lat) - 1))))]
                rows.append((name, lat, span, cpu, p50, p99, m1[0] - m0[0], m1[1] - m0[1]))
        finally:
            proc.terminate()
            proc.wait(timeout=10)
        self.md += ["The sample job (LUT tiles, fractal interpolation) at %d², refined 8-bit PNG returned; "
                    "procbaked on 127.0.0.1 (`--insecure-no-auth --max-previews 4`), %d client threads × %d requests, "
                    "a fresh connection each, after one warm-up request. Slider moves: each request sets one material "
                    "coef or `blend.f2.H` to a value no other request uses (each is baked and encoded). Identical "
                    "requests: the same request every time, answered from the daemon's response cache after the "
                    "warm-up (the bytes of that first answer). CPU per preview: the daemon's CPU time over the "
                    "round / requests (load on the shared machine stretches latency more than this). Value memo: "
                    "the function look-ups of the round answered from the daemon's memo of function values at "
                    "preview rows / evaluated (`procbake_preview_value_cache_total`, preview-value-cache-mb): a coef "
                    "move evaluates no function, an f2.H move f2 only."
                    % (side, clients, per_client), "",
                    "| requests | kind | p50 | p99 | max | throughput | CPU per preview | value memo hits / misses |",
                    "|---|---|---|---|---|---|---|---|"]
        for name, lat, span, cpu, p50, p99, hits, misses in rows:
            self.md.append("| %d | %s | %.1f ms | %.1f ms | %.1f ms | %.1f previews/s | %.1f ms | %d / %d |" % (
                len(lat), name, p50 * 1e3, p99 * 1e3, lat[-1] * 1e3, len(lat) / span, cpu * 1e3 / len(lat), hits,
                misses))
        self.md.append("")
        if not self.q:
            _, _, _, cpu, p50, p99, _, _ = rows[0]
            self.target("preview 512² p50 < 50 ms and p99 < 150 ms with 4 clients", p50 < 0.05 and p99 < 0.15,
                        "slider moves: p50 %.1f ms, p99 %.1f ms, %.1f ms CPU per preview" % (
                            p50 * 1e3, p99 * 1e3, cpu * 1e3 / n))

    def write(self):
        head = ["# Performance", "",
                "Produced by `scripts/performance.sh` (bench/peers.py) on %s, %s, %d CPUs (%s); %s. "
                "The machine is shared, so every comparison is a ratio of runs made one after the other in the "
                "same invocation; medians of %d run(s), spread in parentheses." % (
                    datetime.date.today().isoformat(), platform.processor() or platform.machine(), os.cpu_count(),
                    cpu_model(), "quick mode (sizes shrunk: structure only, numbers meaningless)" if self.q else "full mode",
                    self.runs), ""]
        tgt = ["## Targets (issue 6)", "", "| target | result | measured |", "|---|---|---|"]
        tgt += ["| %s | %s | %s |" % t for t in self.targets]
        tgt += [""]
        notes_path = os.path.join(ROOT, "bench", "performance_notes.md")
        notes = open(notes_path).read().splitlines() if os.path.exists(notes_path) else []
        text = "\n".join(head + tgt + self.md + notes) + "\n"
        os.makedirs(os.path.dirname(os.path.abspath(self.a.out)), exist_ok=True)
        with open(self.a.out, "w") as f:
            f.write(text)
        print(text)


def cpu_model():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "performance.md"))
    ap.add_argument("--work", default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--big", action="store_true", help="add 16384² and 32768² to the scaling table")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--only", default="noise,blender,povray,oiiotool,scaling,threads,preview")
    a = ap.parse_args()
    b = Bench(a)
    for part in a.only.split(","):
        t0 = time.time()
        getattr(b, part)()
        print("bench %s: %.1f s" % (part, time.time() - t0), file=sys.stderr)
    b.write()
    if a.work is None:
        shutil.rmtree(b.work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
