"""What the preview tests share (preview_cache_test.py, preview_value_memo_test.py): a small
texture in the sample job's four material colours and one POST /v1/preview."""
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "service"))
import common  # noqa: E402

# The sample job's colour table (scripts/sample/job.json), as 8-bit sRGB.
COLOURS = [(0x30, 0x50, 0xa0), (0xc0, 0xa8, 0x70), (0x4a, 0x7a, 0x30), (0x7a, 0x70, 0x68)]


def texture(changed=None, side=24, material=None, brighter=1):
    """side² texels in four bands of the sample's material colours; `changed` = (x, y): that
    texel `brighter` codes brighter in red (the same material), or of material `material`'s
    colour."""
    def pixel(x, y):
        r, g, b = COLOURS[(x + 2 * y) * 4 // (3 * side) % 4]
        if (x, y) == changed:
            return COLOURS[material] if material is not None else (r + brighter, g, b)
        return (r, g, b)
    return common.png(side, side, pixel)


def preview(checker, d, job, tex, token=None, query=""):
    """POST /v1/preview of `job` with texture `tex` to daemon `d`; checks for a PNG answer."""
    body, ctype = common.multipart([("job", "job.json", json.dumps(job).encode(), "application/json"),
                                    ("texture", "texture.png", tex, "image/png")])
    st, _, png = common.request(d, "POST", "/v1/preview" + query, body, {"Content-Type": ctype}, token=token,
                                timeout=120)
    checker.check(st == 200 and png[:4] == b"\x89PNG", "preview 200: %s %s" % (st, png[:300]))
    return png
