#!/usr/bin/env python3
"""The value memo of POST /v1/preview (issue 17 item 4, engine/value_memo.h), over real
loopback HTTP.

A tuning page's slider moves, sent to a daemon with the memo (the default) and to one with
it off (--preview-value-cache-mb 0); both have the response cache off, so every request is
baked. Each answer of the memo daemon must be byte for byte the off daemon's, and the
memo's counters (procbake_preview_value_cache_total in /metrics) must show what was reused:
a coef move evaluates nothing again (no miss), a move of f2's H, of one material's
parameter or of R's parameters misses that function only (hits and misses), a changed texel
or another region still answers right. With LUT tiles (the sample job) and without. Bounds:
a memo of 1 entry and one of 0 MiB (off) answer the same bytes; entries never exceed the
flag; the gauges report what is held; entries are per tenant (bob's identical preview hits
nothing alice left).
usage: preview_value_memo_test.py PROCBAKED SOURCE_DIR"""
import copy
import json
import os
import re
import sys

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
sys.path.insert(0, here)
import common  # noqa: E402
import preview_common  # noqa: E402

c = common.Checker("preview_value_memo_test")
NO_ANSWERS = ["--preview-response-cache-mb", "0"]


def texture(changed=None, side=24, material=None):
    return preview_common.texture(changed, side, material, brighter=9)


def preview(d, job, tex, token=None, query=""):
    return preview_common.preview(c, d, job, tex, token, query)


def memo(d, token=None):
    st, _, text = common.request(d, "GET", "/metrics", token=token)
    text = text.decode()
    out = {}
    for key in ("result=\"hit\"", "result=\"miss\"", "of=\"bytes\"", "of=\"entries\""):
        m = re.search(r"^procbake_preview_value_cache(?:_total)?\{%s\} (\d+)$" % re.escape(key), text, re.M)
        out[key.split("=")[1].strip('"')] = int(m.group(1)) if m else None
    return out


def moves(job):
    """(name, job, texture changed, query, what the memo must show) of a tuning session."""
    def moved(f):
        j = copy.deepcopy(job)
        f(j)
        return j
    return [
        ("the first preview", job, False, "", "cold"),
        ("one material coef", moved(lambda j: j["materials"][1].update(coef=0.73)), False, "", "all hits"),
        ("the same coef moved again", moved(lambda j: j["materials"][1].update(coef=0.21)), False, "", "all hits"),
        ("blend.f2.H", moved(lambda j: j["blend"]["f2"].update(H=0.63)), False, "", "some misses"),
        ("one material's H", moved(lambda j: j["materials"][2].update(H=0.41)), False, "", "some misses"),
        ("R's H", moved(lambda j: j["interpolation"].update(H=0.55)), False, "", "some misses"),
        ("R's lacunarity", moved(lambda j: j["interpolation"].update(lacunarity=2.6)), False, "", "some misses"),
        ("R's scale", moved(lambda j: j["interpolation"].update(scale=1.5)), False, "", "some misses"),
        ("the seed", moved(lambda j: j.update(seed=8)), False, "", "cold"),
        ("one texel, brighter", job, "brighter", "", "all hits"),  # the same functions at the same points
        ("one texel, another material", job, "material", "", "some misses"),
        ("a region", job, False, "?region=8,4,40,30", "cold"),  # other points: the region's columns only
        ("back to the first", job, False, "", "all hits"),
    ]


def session(name, job, warm, cold, textures):
    base = None
    for what, j, texel, query, expect in moves(job):
        t = textures[texel]
        before = memo(warm)
        got = preview(warm, j, t, query=query)
        base = base or got
        c.check((got == base) == (what in ("the first preview", "back to the first")),
                "%s, %s: the preview changes with the move (only)" % (name, what))
        after = memo(warm)
        hits, misses = after["hit"] - before["hit"], after["miss"] - before["miss"]
        c.check(got == preview(cold, j, t, query=query), "%s, %s: the memo daemon's bytes = the off daemon's" %
                (name, what))
        ok = {"cold": hits == 0 and misses > 0, "all hits": hits > 0 and misses == 0,
              "some misses": hits > 0 and misses > 0}[expect]
        c.check(ok, "%s, %s: %s expected, got %d hits, %d misses" % (name, what, expect, hits, misses))


def main():
    procbaked, src = os.path.abspath(sys.argv[1]), sys.argv[2]
    with open(os.path.join(src, "scripts", "sample", "job.json")) as f:
        job = json.load(f)
    job.update({"texture": "texture.png", "output": {"scale": 4}, "outputs": ["refined"]})
    direct = copy.deepcopy(job)
    direct.pop("lut")
    tmp = common.tmpdir("procbake-preview-memo-")
    warm = common.Daemon(procbaked, os.path.join(tmp, "warm"), auth=False, args=NO_ANSWERS)
    cold = common.Daemon(procbaked, os.path.join(tmp, "cold"), auth=False,
                         args=NO_ANSWERS + ["--preview-value-cache-mb", "0"])
    one = common.Daemon(procbaked, os.path.join(tmp, "one"), auth=False,
                        args=NO_ANSWERS + ["--preview-value-cache-entries", "1"])
    scoped = common.Daemon(procbaked, os.path.join(tmp, "scoped"), args=NO_ANSWERS)  # two tenants
    daemons = (warm, cold, one, scoped)
    try:
        for d in daemons:
            os.makedirs(d.data)
            d.start()
        textures = {False: texture(), "brighter": texture(changed=(5, 7)),
                    "material": texture(changed=(5, 7), material=3)}
        tex = textures[False]
        session("LUT tiles", job, warm, cold, textures)
        session("direct", direct, warm, cold, textures)
        m = memo(cold)
        c.check(m["hit"] == 0 and m["miss"] == 0 and m["entries"] == 0 and m["bytes"] == 0,
                "--preview-value-cache-mb 0: the memo is off (nothing looked up or held): %s" % m)
        m = memo(warm)
        c.check(0 < m["entries"] <= 65536 and m["bytes"] > 0, "the memo holds what it says: %s" % m)
        for what, j, texel, query, _ in moves(job)[:4]:
            t = textures[texel]
            c.check(preview(one, j, t, query=query) == preview(cold, j, t, query=query),
                    "a memo of 1 entry, %s: the off daemon's bytes" % what)
            c.check(memo(one)["entries"] <= 1, "a memo of 1 entry holds at most 1: %s" % memo(one))
        alice, bob = common.TOKENS["alice"], common.TOKENS["bob"]
        preview(scoped, job, tex, alice)
        m0 = memo(scoped, alice)
        preview(scoped, job, tex, bob)
        m1 = memo(scoped, alice)
        preview(scoped, job, tex, alice)
        m2 = memo(scoped, alice)
        c.check(m1["hit"] == m0["hit"] and m1["miss"] > m0["miss"] and m2["hit"] > m1["hit"],
                "memo entries are per tenant: %s -> %s -> %s" % (m0, m1, m2))
    finally:
        for d in daemons:
            d.stop()
        if c.failed:
            print(warm.tail())
        common.cleanup(tmp)
    c.done()


if __name__ == "__main__":
    main()
