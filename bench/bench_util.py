"""Helpers the benchmark scripts share (bench/peers.py, bench/peers_threads.py): running a
command with its wall time and peak RSS, and medians with their spread."""
import os
import statistics
import subprocess
import threading
import time


def run(cmd, cwd=None, env=None, timeout=1800):
    """Runs cmd; returns (wall seconds, peak RSS bytes, stdout text). Raises on failure."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    out = []
    reader = threading.Thread(target=lambda: out.append(p.stdout.read()))
    reader.start()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    reader.join()
    p.returncode = os.waitstatus_to_exitcode(status)
    text = out[0].decode(errors="replace") if out else ""
    if p.returncode != 0:
        raise RuntimeError("%s exited %d:\n%s" % (" ".join(cmd), p.returncode, text[-3000:]))
    return wall, ru.ru_maxrss * 1024, text


def stats(values):
    v = sorted(values)
    return {"median": statistics.median(v), "min": v[0], "max": v[-1], "runs": len(v)}


def fmt_s(st):
    if st["runs"] == 1:
        return "%.3f s" % st["median"]
    return "%.3f s (%.3f–%.3f)" % (st["median"], st["min"], st["max"])
