"""The threads table of docs/performance.md (bench/peers.py runs it as `--only threads`):
the bake stages on 1 and 2 threads, pair by pair, each bake next to the machine's own
figure for a loop whose threads share nothing (bench/threads_ceiling.cpp)."""
import re

from bench_util import fmt_s, run, stats


def ceiling_seconds(b, threads):
    """Wall seconds of bench/threads_ceiling.cpp on `threads` threads, each running the same
    register-only chain (no memory, nothing shared): 2 × its 1-thread time over its
    2-thread time is what this machine gives a perfectly parallel loop at that moment."""
    _, _, out = run([b.ceiling_exe, "--threads", str(threads)])
    m = re.search(r"seconds\s+([0-9.]+)", out)
    if not m:
        raise RuntimeError("procbake_threads_ceiling printed no seconds:\n" + out)
    return float(m.group(1))


def threads(b):
    side = 128 if b.q else 2048
    b.md += ["## Threads: the bake stage, 1 against 2 threads", "",
             "`procbake bench bake` in a fresh process per run: the strips `procbake bake` bakes, each "
             "dropped once baked, so the bake stages run with no writer thread beside them. *Machine*: "
             "`procbake_threads_ceiling` (bench/threads_ceiling.cpp) next to each bake of the pair, on the "
             "same thread count: every thread runs the same chain of multiply-adds in registers, touching "
             "no memory and sharing nothing, so 2 × its 1-thread time over its 2-thread time is what this "
             "VM gives a perfectly parallel loop at that moment (its two vCPUs slow down when both are "
             "busy, by an amount that moves with what the host runs beside them). *Of the machine's*: "
             "the bake's speed-up over the machine's, pair by pair. *Busy*: the 2-thread bake's CPU time over "
             "2 × its wall time (1 = neither thread ever waited); *CPU cost*: its CPU time over the 1-thread "
             "bake's, for the same work (above 1: each thread ran slower beside the other). A bake can beat "
             "the machine's figure "
             "(a likely reason, not measured: part of a bake's time waits on memory, which a slower "
             "core stretches less).", ""]
    rows = []
    jobs = [("sample, direct", b.sample_job(side, lut=False))]
    if not b.q:
        jobs.append(("sample, LUT tiles", b.sample_job(side, lut=True)))
    # 11 pairs: on this VM one pair's ratio ranged 1.42-2.43 within an hour (2026-12-17), so
    # the median of 7 still moved by a few % from run to run.
    pairs = 1 if b.q else max(b.runs, 11)
    for name, job in jobs:
        # The bake stages alone (bench bake: no writer thread beside them). 1 and 2
        # threads back to back, a ratio per pair, the order alternating from pair to
        # pair: this VM's speed drifts between runs by more than the thread count changes
        # (a fresh process faults its pages in at a cost that varies), so only
        # back-to-back runs compare.
        t1, t2, ratios, machine, share, busy, cost = [], [], [], [], [], [], []
        for i in range(pairs):
            r, n = {}, {}
            for t in (1, 2) if i % 2 == 0 else (2, 1):  # each bake next to the machine's loop
                r[t] = b.bake_alone("thr%d" % t, job, threads=t, runs=1)
                n[t] = ceiling_seconds(b, t)
            w1, w2 = r[1]["compute"]["median"], r[2]["compute"]["median"]
            t1.append(w1)
            t2.append(w2)
            ratios.append(w1 / w2)
            busy.append(r[2]["cpu"]["median"] / (2 * w2))
            cost.append(r[2]["cpu"]["median"] / r[1]["cpu"]["median"])
            machine.append(2 * n[1] / n[2])
            share.append(ratios[-1] / machine[-1])
        rows.append((name, stats(t1), stats(t2), stats(ratios), stats(machine), stats(share), stats(busy),
                     stats(cost)))
    b.md += ["%d pairs per job (1 thread then 2, then 2 then 1, alternating); medians of the pairs' ratios, "
             "their range in parentheses." % pairs, "",
             "| job (%d²) | 1 thread | 2 threads | speed-up | machine | of the machine's | busy | CPU cost |" % side,
             "|---|---|---|---|---|---|---|---|"]
    rng = lambda st: "**%.2f×** (%.2f–%.2f)" % (st["median"], st["min"], st["max"])
    pct = lambda st: "%.1f %% (%.1f–%.1f)" % (100 * st["median"], 100 * st["min"], 100 * st["max"])
    for name, s1, s2, sp, mc, sh, bu, co in rows:
        b.md.append("| %s | %s | %s | %s | %.2f× (%.2f–%.2f) | %.0f %% (%.0f–%.0f) | %s | %.3f (%.3f–%.3f) |" %
                    (name, fmt_s(s1), fmt_s(s2), rng(sp), mc["median"], mc["min"], mc["max"],
                     100 * sh["median"], 100 * sh["min"], 100 * sh["max"], pct(bu), co["median"], co["min"],
                     co["max"]))
    b.md += [""]
    text = ", ".join("%s %.2f× (machine %.2f×, %.0f %% of it; threads busy %.1f %%)" %
                     (r[0], r[3]["median"], r[4]["median"], 100 * r[5]["median"], 100 * r[6]["median"])
                     for r in rows)
    # Per job: under 1.9× is "cannot be met here" only where, in that job's own pairs, the
    # loop that shares nothing scaled below 1.9× too and the bake reached at least 95 % of
    # it (1.9 / 2); any other shortfall is the code's, and reads "missed".
    short = [r for r in rows if r[3]["median"] < 1.9]
    excused = [r for r in short if r[4]["median"] < 1.9 and r[5]["median"] >= 0.95]
    result = None
    if short and len(excused) == len(short):
        result = "**cannot be met here**"
        text += "; " + ", ".join("%s: the loop that shares nothing scaled %.2f× in its pairs" % (r[0], r[4]["median"])
                                 for r in short)
    elif short:
        text += "; short of the machine's own figure: " + ", ".join(r[0] for r in short if r not in excused)
    b.target("2 threads ≥ 1.9× one thread on the bake stage", not short, text, result)
