#!/usr/bin/env python3
"""CTest `bench_accuracy`: `procbake bench accuracy --quick` writes a CSV, a Markdown
report and an SVG plot with a row for every knob setting of every job. Checks structure
and physics that must hold at any speed (never timings)."""
import csv
import math
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

KNOBS = {"interpolation", "lut", "octaves", "band_limit", "samples"}
JOBS = {"sample", "smooth", "labels"}


def main() -> int:
    cli, source = sys.argv[1], Path(sys.argv[2])
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "acc"
        subprocess.run([cli, "bench", "accuracy", "--quick", "--out", str(out),
                        "--sample", str(source / "scripts/sample/job.json")], check=True)
        rows = list(csv.DictReader((out / "accuracy.csv").open()))
        assert rows, "accuracy.csv has no rows"
        assert {r["job"] for r in rows} == JOBS, {r["job"] for r in rows}
        for job in JOBS:
            mine = [r for r in rows if r["job"] == job]
            # Every knob, the noise row, and on the sample the 4 Mpx (here: doubled) pair.
            extra = {"noise", "size"} if job == "sample" else {"noise"}
            assert {r["knob"] for r in mine} == KNOBS | extra, (job, {r["knob"] for r in mine})
            assert any(r["pareto"] == "1" for r in mine), f"{job}: no Pareto point"
            for r in mine:
                for k in ("fixed_ms_min", "fixed_ms_spread", "ns_per_px_min", "ns_per_px_spread", "cpu_ms_per_mp_min",
                          "cpu_ms_per_mp_spread", "wall_ms_per_mp_min", "rmse", "max", "psnr_db"):
                    v = float(r[k])
                    assert math.isfinite(v) and v >= 0, (job, r["knob"], r["value"], k, v)
                # The whole bake is the fixed part plus the per-pixel part.
                px = int(r["width"]) * int(r["height"])
                whole = float(r["fixed_ms_min"]) + float(r["ns_per_px_min"]) * px * 1e-6
                assert float(r["cpu_ms_per_mp_min"]) * px * 1e-6 >= 0.99 * whole - 1e-3, r
                assert float(r["max"]) >= float(r["rmse"]), r
                assert int(r["runs"]) >= 1
            by = {(r["knob"], r["value"]): r for r in mine}
            # Supersampling converges to the 16-sample reference; nearest is the jaggy baseline.
            assert float(by[("samples", "16")]["rmse"]) < float(by[("samples", "1")]["rmse"]), job
            assert float(by[("interpolation", "nearest")]["rmse"]) > float(by[("samples", "16")]["rmse"]), job
            # The tiles' own error falls as they grow.
            assert float(by[("lut", "2")]["lut_rmse_vs_direct"]) > float(by[("lut", "32")]["lut_rmse_vs_direct"]), job
            # The report's LUT figure is against direct evaluation: a direct row has none.
            assert by[("lut", "direct")]["lut_rmse_vs_direct"] == "", job
        md = (out / "accuracy.md").read_text()
        table_rows = [l for l in md.splitlines()
                      if l.startswith("| ") and l.count("|") == 12 and not l.startswith("| knob |")]
        assert len(table_rows) == len(rows), (len(table_rows), len(rows))
        assert "accuracy.svg" in md and "Fitted model" in md
        svg = ET.parse(out / "accuracy.svg").getroot()
        ns = "{http://www.w3.org/2000/svg}"
        lines = svg.findall(f"{ns}polyline")
        # One curve per knob per job, plus one Pareto front per job.
        assert len(lines) == len(JOBS) * (len(KNOBS) + 1), len(lines)
        assert len(svg.findall(f"{ns}circle")) > len(rows)
    print(f"bench accuracy --quick: {len(rows)} rows, CSV/MD/SVG consistent")
    return 0


if __name__ == "__main__":
    sys.exit(main())
