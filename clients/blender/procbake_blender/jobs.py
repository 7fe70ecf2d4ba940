"""Background jobs: a worker thread does every HTTP call (submit, poll, download); the main
thread applies the results in drain(). Events go worker → main through a queue.Queue;
requests (cancel) go main → worker through Job.cancel_requested (a threading.Event).

Applying a result may be long (loading a dozen images, building a node group of hundreds
of nodes): on_done may return a generator, which drain() advances for at most
APPLY_BUDGET_S per call, so the UI never freezes for the whole apply."""
import os
import queue
import threading
import time

import bpy

from .client import Client, ProcbakeError

POLL_S = 0.25
APPLY_BUDGET_S = 0.04   # per drain() call while a result is being applied
_events = queue.Queue()
_jobs = {}          # local key -> Job
_lock = threading.Lock()
_timer_running = False
_handlers = {}      # event kind -> callable(job, payload), set by ui


class Job:
    def __init__(self, key, server, token, job_doc, images, folder, on_done):
        self.key = key
        self.server, self.token = server, token
        self.job_doc, self.images = job_doc, images
        self.folder = folder
        self.on_done = on_done      # main-thread callable(job) once files are in place
        self.job_id = ""
        self.state = "submitting"
        self.progress = 0.0
        self.error = ""
        self.files = {}
        self.cancel_requested = threading.Event()
        self.thread = None
        self.running_since = None   # time.monotonic() when the server first said running
        self.applying = None        # the on_done generator while it is being applied
        self.apply_ticks = 0
        self.apply_max_tick_s = 0.0
        self.apply_steps = []       # seconds per generator step (the tests print them)

    def eta_s(self):
        """Seconds left, extrapolated from the progress since the job started running;
        None before there is anything to extrapolate from."""
        if self.running_since is None or not (0.02 < self.progress < 1.0):
            return None
        elapsed = time.monotonic() - self.running_since
        return elapsed / self.progress * (1.0 - self.progress)


def _post(job, kind, **payload):
    _events.put((job.key, kind, payload))


def _run(job):
    """Worker thread: never touches bpy."""
    try:
        c = Client(job.server, job.token)
        job_id = c.submit(job.job_doc, job.images)
        # One folder per bake: a rebake never overwrites files an earlier material reads.
        folder = job.folder.replace("{job_id}", job_id)
        _post(job, "submitted", job_id=job_id, folder=folder)
        failures = 0
        while True:
            if job.cancel_requested.is_set():
                c.cancel(job_id)
                _post(job, "state", state="canceling", progress=0.0)
                job.cancel_requested.clear()
            try:
                st = c.status(job_id)
                failures = 0
            except ProcbakeError as e:
                # The daemon may be restarting: an acknowledged job is never lost.
                failures += 1
                if e.status not in (0, 500, 502, 503, 504) or failures > 40:
                    raise
                time.sleep(0.5)
                continue
            _post(job, "state", state=st["state"], progress=float(st.get("progress") or 0.0))
            if st["state"] in ("succeeded", "failed", "canceled"):
                break
            time.sleep(POLL_S)
        if st["state"] != "succeeded":
            err = st.get("error") or {}
            _post(job, "finished", state=st["state"], error=err.get("message", st["state"]))
            return
        files = c.download(job_id, folder, should_stop=job.cancel_requested.is_set)
        _post(job, "downloaded", files=files)
    except ProcbakeError as e:
        _post(job, "finished", state="failed", error=e.message)
    except Exception as e:  # a worker must report, never die silently
        _post(job, "finished", state="failed", error="%s: %s" % (type(e).__name__, e))


def submit(server, token, job_doc, images, folder, on_done):
    """Starts a job on the worker thread; returns its Job (updated by drain())."""
    key = "k%d" % int(time.time() * 1e6)
    job = Job(key, server, token, job_doc, images, folder, on_done)
    with _lock:
        _jobs[key] = job
    job.thread = threading.Thread(target=_run, args=(job,), name="procbake-" + key, daemon=True)
    job.thread.start()
    start_timer()
    return job


def cancel(job):
    job.cancel_requested.set()


def active_jobs():
    with _lock:
        return list(_jobs.values())


def on(kind, fn):
    _handlers[kind] = fn


def _advance(job, deadline):
    """Runs the job's apply generator until it ends or the deadline passes."""
    t0 = time.monotonic()
    try:
        while time.monotonic() < deadline:
            ts = time.monotonic()
            try:
                next(job.applying)
            finally:
                job.apply_steps.append(time.monotonic() - ts)
    except StopIteration:
        job.applying = None
        job.state, job.progress = "succeeded", 1.0
    except Exception as e:
        job.applying = None
        job.state, job.error = "failed", "applying the result: %s: %s" % (type(e).__name__, e)
    job.apply_ticks += 1
    job.apply_max_tick_s = max(job.apply_max_tick_s, time.monotonic() - t0)


def drain():
    """Main thread: applies every pending event, then advances results being applied for
    at most APPLY_BUDGET_S. Returns the timer interval."""
    t_start = time.monotonic()
    while True:
        try:
            key, kind, payload = _events.get_nowait()
        except queue.Empty:
            break
        with _lock:
            job = _jobs.get(key)
        if job is None:
            continue
        if kind == "submitted":
            job.job_id = payload["job_id"]
            job.folder = payload["folder"]
            job.state = "queued"
        elif kind == "state":
            job.state, job.progress = payload["state"], payload["progress"]
            if job.state == "running" and job.running_since is None:
                job.running_since = time.monotonic()
        elif kind == "downloaded":
            job.files = payload["files"]
            job.state, job.progress = "applying", 1.0
            try:
                r = job.on_done(job)
                if hasattr(r, "__next__"):
                    job.applying = r
                else:
                    job.state = "succeeded"
            except Exception as e:
                job.state, job.error = "failed", "applying the result: %s: %s" % (type(e).__name__, e)
        elif kind == "finished":
            job.state, job.error = payload["state"], payload["error"]
        fn = _handlers.get("update")
        if fn:
            fn(job)
    deadline = t_start + APPLY_BUDGET_S
    for job in active_jobs():
        if job.applying is not None and time.monotonic() < deadline:
            _advance(job, deadline)
            fn = _handlers.get("update")
            if fn:
                fn(job)
    _redraw()
    applying = any(j.applying is not None for j in active_jobs())
    return 0.01 if applying else POLL_S


def wait(job, timeout=120.0):
    """For scripts and tests in background mode: drains until the job ends."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        drain()
        if job.state in ("succeeded", "failed", "canceled") and job.applying is None and \
                (job.thread is None or not job.thread.is_alive()):
            drain()
            return job.state
        time.sleep(0.05)
    raise TimeoutError("procbake job %s did not finish within %.0f s" % (job.job_id, timeout))


def _redraw():
    try:
        for win in bpy.context.window_manager.windows:
            for area in win.screen.areas:
                if area.type == "NODE_EDITOR":
                    area.tag_redraw()
    except (AttributeError, ReferenceError):
        pass


def _timer():
    if not _timer_running:
        return None
    return drain()


def start_timer():
    global _timer_running
    if not _timer_running:
        _timer_running = True
        if not bpy.app.timers.is_registered(_timer):
            bpy.app.timers.register(_timer, first_interval=POLL_S, persistent=True)


def stop():
    global _timer_running
    _timer_running = False
    for j in active_jobs():
        j.cancel_requested.set()
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)


def default_results_dir():
    return os.path.join(os.path.expanduser("~"), "procbake")


def results_base(prefs_dir):
    """(folder, warning): where a bake's results go. Beside a saved .blend: its
    `procbake/` folder. Unsaved: the preferences' folder (default ~/procbake), never
    Blender's temp folder, which is deleted when Blender quits; the warning says so."""
    if bpy.data.filepath:
        return os.path.join(os.path.dirname(bpy.data.filepath), "procbake"), ""
    base = prefs_dir or ""
    if not base or base.startswith("//"):
        base = default_results_dir()
    base = os.path.abspath(os.path.expanduser(base))
    return base, ("the .blend is not saved: results go to %s (add-on preferences); save the file "
                  "first to keep them beside it with relative paths" % base)
