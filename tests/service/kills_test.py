"""A crash loop does not fail innocent jobs (issue 15, D5).

One slow job runs on a daemon with the default --max-attempts (3); the daemon is killed
with SIGKILL three times while the job is running (restarted on the same data folder each
time), and nothing else finishes in between. Deaths that let no other job finish are not
the job's fault (the poison-pill rule, docs/reliability.md), so the job must still
succeed. Without the rule the third restart marked it
failed ("the daemon stopped during this job 3 times")."""
import json
import os
import time

from common import Checker, Daemon, TOKENS, cleanup, parse_args, png, request, small_job, submit, tmpdir, wait_state

procbaked, procbake, src = parse_args()
c = Checker("kills")
root = tmpdir("pb-kills-")
data = os.path.join(root, "data")
tok = TOKENS["alice"]
d = Daemon(procbaked, data, args=["--workers", "1", "--bake-threads", "1"])
try:
    d.start()
    slow = small_job(output={"width": 2048, "height": 2048}, interpolation={"mode": "fractal"})
    st, _, p = submit(d, slow, {"texture": png(16, 16)}, token=tok)
    c.check(st == 202, "slow job accepted: %s" % st)
    jid = p["id"]
    for k in range(3):
        j = wait_state(d, jid, token=tok, states=("running", "succeeded", "failed"), timeout=60)
        c.check(j["state"] == "running", "kill %d: the job is running (%s)" % (k + 1, j["state"]))
        time.sleep(0.3)
        d.kill9()
        d.start()
    j = wait_state(d, jid, token=tok, timeout=180)
    print("after three kills: state %s, attempts %s, error %s" % (j["state"], j["attempts"], j.get("error")))
    c.check(j["state"] == "succeeded", "the job survives three kills with the default max-attempts: %s %s" %
            (j["state"], j.get("error")))
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root)
c.done()
