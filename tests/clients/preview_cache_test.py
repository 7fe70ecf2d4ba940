#!/usr/bin/env python3
"""The decoded-input cache of POST /v1/preview (issue 17 item 4), over real loopback HTTP.

Two daemons: one with the cache (at most 2 entries), one with it off (--preview-cache-mb 0,
every preview decoded cold). Each preview from the cached daemon must be byte for byte the
PNG the uncached daemon returns for the same request (both encode the same way), a repeat
must hit (procbake_preview_cache_total in /metrics), and a changed input must never be
served from a stale entry: one texel of the texture, one material coef and the job's
colour space (another decode of the same bytes) each change the preview. The bounds hold:
entries never exceed --preview-cache-entries (least recently used out first) and an image
over --preview-cache-mb is not kept. Entries are per tenant.

The response cache (whole PNGs of identical requests): a repeat is a hit with the bytes the
cold daemon gives; a request that differs in any part of the key (one coef, one texel, the
region, the depth, the tenant) is a miss and gets its own cold bytes; entries are bounded
by --preview-response-cache-entries and the bytes gauge is the sum of the PNGs kept.
usage: preview_cache_test.py PROCBAKED SOURCE_DIR"""
import json
import os
import re
import sys

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
sys.path.insert(0, here)
import common  # noqa: E402
import preview_common  # noqa: E402

c = common.Checker("preview_cache_test")


def texture(changed=None, side=24):
    return preview_common.texture(changed, side, brighter=1)


def preview(d, job, tex, token=None, query=""):
    return preview_common.preview(c, d, job, tex, token, query)


def cache_metrics(d, token=None, name="preview_cache"):
    st, _, text = common.request(d, "GET", "/metrics", token=token)
    text = text.decode()
    out = {}
    for key in ("result=\"hit\"", "result=\"miss\"", "of=\"bytes\"", "of=\"entries\""):
        m = re.search(r"^procbake_%s(?:_total)?\{%s\} (\d+)$" % (name, re.escape(key)), text, re.M)
        out[key.split("=")[1].strip('"')] = int(m.group(1)) if m else None
    return out


def responses(d, cold, job, coef, tex, tex_texel):
    """The response cache of daemon `d` (2 entries, two tenants) against the uncached `cold`."""
    alice, bob = common.TOKENS["alice"], common.TOKENS["bob"]

    def answer(name, j, t, query, expect, token=alice):
        before = cache_metrics(d, alice, "preview_response_cache")
        got = preview(d, j, t, token, query)
        after = cache_metrics(d, alice, "preview_response_cache")
        c.check(after[expect] == before[expect] + 1, "response cache, %s: a %s: %s -> %s" %
                (name, expect, before, after))
        c.check(got == preview(cold, j, t, query=query), "response cache, %s: the cold daemon's bytes" % name)
        return got

    base = answer("a first request", job, tex, "", "miss")
    c.check(answer("the same request again", job, tex, "", "hit") == base, "a hit gives the first answer's bytes")
    # The same job in another text (indented, keys in another order): the same key.
    shuffled = json.loads(json.dumps(job, indent=3, sort_keys=True))
    answer("the same job, keys reordered", dict(reversed(list(shuffled.items()))), tex, "", "hit")
    for name, j, t, query in [("one material coef", coef, tex, ""), ("one texel", job, tex_texel, ""),
                              ("a region", job, tex, "?region=8,4,40,30"), ("16-bit depth", job, tex, "?depth=16"),
                              ("another region", job, tex, "?region=8,4,40,31")]:
        preview(d, job, tex, alice)  # the base answer most recently used: kept in the 2 entries
        c.check(answer(name, j, t, query, "miss") != base, "response cache, %s: another answer" % name)
    preview(d, job, tex, alice)
    before = cache_metrics(d, alice, "preview_response_cache")
    preview(d, job, tex, bob)
    after = cache_metrics(d, alice, "preview_response_cache")
    c.check(after["miss"] == before["miss"] + 1, "response cache: another tenant's identical request is a miss")
    # Kept now (2 entries, least recently used out): alice's and bob's answers to the base request.
    kept = [base, base]
    m = cache_metrics(d, alice, "preview_response_cache")
    c.check(m["entries"] == 2 and m["bytes"] == sum(len(p) for p in kept),
            "response cache bounded by 2 entries, bytes = the PNGs kept (%d): %s" % (sum(len(p) for p in kept), m))


def main():
    procbaked, src = os.path.abspath(sys.argv[1]), sys.argv[2]
    with open(os.path.join(src, "scripts", "sample", "job.json")) as f:
        job = json.load(f)
    job.update({"texture": "texture.png", "output": {"scale": 4}, "outputs": ["refined"]})
    tmp = common.tmpdir("procbake-preview-cache-")
    warm = common.Daemon(procbaked, os.path.join(tmp, "warm"), auth=False, args=["--preview-cache-entries", "2"])
    cold = common.Daemon(procbaked, os.path.join(tmp, "cold"), auth=False,
                         args=["--preview-cache-mb", "0", "--preview-response-cache-mb", "0"])
    small = common.Daemon(procbaked, os.path.join(tmp, "small"), auth=False, args=["--preview-cache-mb", "1"])
    scoped = common.Daemon(procbaked, os.path.join(tmp, "scoped"))  # with tokens: two tenants
    answers = common.Daemon(procbaked, os.path.join(tmp, "answers"), args=["--preview-response-cache-entries", "2"])
    try:
        for d in (warm, cold, small, scoped, answers):
            os.makedirs(d.data)
            d.start()
        tex, tex_texel = texture(), texture(changed=(5, 7))
        coef = json.loads(json.dumps(job))
        coef["materials"][3]["coef"] = job["materials"][3]["coef"] + 0.05
        linear = dict(job, colorspace="linear")

        first = preview(warm, job, tex)
        again = preview(warm, job, tex)
        m = cache_metrics(warm)
        c.check(m["miss"] == 1 and m["hit"] == 1, "first preview decodes, the repeat hits: %s" % m)
        c.check(first == again, "a cache hit gives the bytes of the cold preview")
        c.check(first == preview(cold, job, tex), "cached daemon = uncached daemon, same request")

        cases = [("one texel of the texture", job, tex_texel, "miss"), ("one material coef", coef, tex, "hit"),
                 ("the job's colour space", linear, tex, "miss")]
        for name, j, t, expect in cases:
            before = cache_metrics(warm)
            got = preview(warm, j, t)
            after = cache_metrics(warm)
            c.check(after[expect] == before[expect] + 1, "%s: the texture lookup is a %s: %s -> %s" %
                    (name, expect, before, after))
            c.check(got != first, "%s changed: the preview changes (no stale entry)" % name)
            c.check(got == preview(cold, j, t), "%s changed: cached daemon = uncached daemon" % name)

        # Three images went in (tex, tex_texel, tex as linear): at most 2 stay. The coef case
        # used tex after tex_texel, so tex_texel was the least recently used: decoded again.
        m = cache_metrics(warm)
        c.check(m["entries"] == 2, "entries bounded by --preview-cache-entries 2: %s" % m)
        texel_cold = preview(cold, job, tex_texel)
        before = cache_metrics(warm)
        c.check(preview(warm, job, tex_texel) == texel_cold, "evicted and decoded again: the cold bytes")
        after = cache_metrics(warm)
        c.check(after["miss"] == before["miss"] + 1, "the least recently used entry was evicted: %s -> %s" %
                (before, after))
        # tex_texel pushed out tex (then the least recently used); tex as linear stayed.
        c.check(preview(warm, linear, tex) == preview(cold, linear, tex) and
                cache_metrics(warm)["hit"] == after["hit"] + 1, "the more recently used entry stayed")

        # 300² texels x 4 floats = 1.44 MB > 1 MiB: never kept.
        big = texture(side=300)
        small_job = dict(job, output={"width": 64, "height": 64})
        small_job.pop("lut")  # a 300² period makes tiles over the preview's LUT cap
        a, b = preview(small, small_job, big), preview(small, small_job, big)
        m = cache_metrics(small)
        c.check(a == b and m["miss"] == 2 and m["hit"] == 0 and m["bytes"] == 0 and m["entries"] == 0,
                "an image over --preview-cache-mb is not kept: %s" % m)
        # Entries are the tenant's own: bob's preview of alice's bytes decodes afresh (no
        # timing tells him alice sent them), alice's repeat hits.
        alice, bob = common.TOKENS["alice"], common.TOKENS["bob"]
        preview(scoped, job, tex, alice)
        m0 = cache_metrics(scoped, alice)
        preview(scoped, job, tex, bob)
        m1 = cache_metrics(scoped, alice)
        preview(scoped, job, tex, alice)
        m2 = cache_metrics(scoped, alice)
        c.check(m1["miss"] == m0["miss"] + 1 and m1["hit"] == m0["hit"] and m2["hit"] == m1["hit"] + 1,
                "cache entries are per tenant: %s -> %s -> %s" % (m0, m1, m2))
        # The cache's footprint is what its gauge says: the tiny textures' pixels.
        c.check(0 < cache_metrics(warm)["bytes"] <= 2 * 24 * 24 * 4 * 4, "bytes gauge: %s" % cache_metrics(warm))
        responses(answers, cold, job, coef, tex, tex_texel)
    finally:
        for d in (warm, cold, small, scoped, answers):
            d.stop()
        if c.failed:
            print(warm.tail())
        common.cleanup(tmp)
    c.done()


if __name__ == "__main__":
    main()
