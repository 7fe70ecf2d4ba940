"""Idempotency under concurrency: 50 simultaneous submits with one Idempotency-Key make
exactly one job and all answer its id; the same key with another body → 422; keys are
per tenant."""
import json
import os
import threading

from common import Checker, Daemon, TOKENS, cleanup, parse_args, png, request, small_job, submit, tmpdir, wait_state

procbaked, procbake, src = parse_args()
c = Checker("idempotency")
root = tmpdir("pb-idem-")
d = Daemon(procbaked, os.path.join(root, "data"), args=["--http-threads", "16"]).start()
alice, bob = TOKENS["alice"], TOKENS["bob"]
try:
    tex = png(8, 8)
    results = [None] * 50
    barrier = threading.Barrier(50)

    def one(i):
        barrier.wait()
        try:
            results[i] = submit(d, small_job(), {"texture": tex}, token=alice, key="same-key-1", timeout=60)
        except Exception as e:  # noqa: BLE001 - recorded as a failure below
            results[i] = (None, {}, str(e))

    threads = [threading.Thread(target=one, args=(i,)) for i in range(50)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(90)
    statuses = [r[0] for r in results]
    ids = {r[2]["id"] for r in results if isinstance(r[2], dict) and "id" in r[2]}
    c.check(statuses.count(202) == 50, "all 50 answered 202: %s %s" % (sorted(set(map(str, statuses))), [r[2] for r in results if r[0] != 202][:3]))
    c.check(len(ids) == 1, "one job id for 50 submits: %s" % ids)
    st, _, data = request(d, "GET", "/v1/jobs", token=alice)
    jobs = json.loads(data)["jobs"]
    c.check(len(jobs) == 1, "exactly one job stored, got %d" % len(jobs))
    replayed = sum(1 for r in results if r[1].get("idempotent-replayed") == "true")
    c.check(replayed == 49, "49 replays marked Idempotent-Replayed, got %d" % replayed)
    jid = ids.pop() if ids else ""
    wait_state(d, jid, token=alice)

    st, _, p = submit(d, small_job(seed=4), {"texture": tex}, token=alice, key="same-key-1")
    c.check(st == 422 and p.get("field") == "Idempotency-Key" and "Idempotency-Key" in p.get("detail", ""),
            "same key + other body → 422: %d %s" % (st, p))
    st, _, p = submit(d, small_job(), {"texture": png(8, 8, lambda x, y: (1, 2, 3))}, token=alice, key="same-key-1")
    c.check(st == 422, "same key + other image → 422: %d" % st)
    st, h, p = submit(d, small_job(), {"texture": tex}, token=alice, key="same-key-1")
    c.check(st == 202 and p.get("id") == jid and p.get("state") == "succeeded" and h.get("location") == "/v1/jobs/" + jid,
            "replay after the job finished answers the same job: %s" % p)
    st, _, p = submit(d, small_job(), {"texture": tex}, token=bob, key="same-key-1")
    c.check(st == 202 and p.get("id") != jid, "another tenant's same key is another job")
    st, _, p1 = submit(d, small_job(), {"texture": tex}, token=alice)
    st, _, p2 = submit(d, small_job(), {"texture": tex}, token=alice)
    c.check(p1.get("id") != p2.get("id"), "without a key, two submits are two jobs")
finally:
    d.stop()
    if c.failed:
        print(d.tail())
    cleanup(root) if not c.failed else print("kept", root)
c.done()
