#!/usr/bin/env python3
"""The container image, really built and run: Debian's dockerd (started here when it is
not running), a debian:12 base image made with debootstrap when it is missing (no image
registry is ever asked: nothing is pulled), the image built from the checkout's files
with docker/Dockerfile, procbaked run from it behind docker/nginx.conf (the nginx image of
docker/nginx.Dockerfile), the sample job submitted through nginx on 127.0.0.1; every
artifact's sha256 must equal a local `procbake bake` of the same job, and the POV-Ray
verification must say `passed` inside the container (docker/README.md: the seccomp
profile and options that let bubblewrap build its sandbox without --privileged).

Fails (never skips) when dockerd cannot start or docker.io is missing: CI machines run it.
Removes the containers and images it made; keeps the debian:12 base image as a cache.

usage: container_test.py PROCBAKE SOURCE_DIR"""
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
import common  # noqa: E402

c = common.Checker("container_test")
BASE = "debian:12"
MIRROR = "http://deb.debian.org/debian"
# Artifacts whose bytes are not a function of the job alone (as in artifact_hashes_test.py).
SKIP = {"report.json"}


def fail(msg):
    print("FAIL: " + msg)
    sys.exit(1)


def docker_cli():
    # Debian's docker.io installs /usr/bin/docker; prefer it over any other client on PATH.
    for p in ("/usr/bin/docker", shutil.which("docker")):
        if p and os.access(p, os.X_OK):
            return p
    return None


def run(cmd, timeout=600, check=True, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, **kw)
    if check and r.returncode != 0:
        fail("%s: exit %d\n%s\n%s" % (" ".join(cmd[:6]), r.returncode, r.stdout[-3000:], r.stderr[-3000:]))
    return r


def daemon_up(docker):
    return subprocess.run([docker, "info"], capture_output=True, timeout=30).returncode == 0


def start_dockerd(docker, tmp):
    """Starts Debian's dockerd the way these machines can run it; returns the Popen."""
    dockerd = shutil.which("dockerd") or "/usr/sbin/dockerd"
    if not os.access(dockerd, os.X_OK):
        fail("dockerd is not installed (scripts/deps.sh test installs docker.io)")
    if os.geteuid() != 0:
        fail("dockerd is not running and only root can start it")
    log = open(os.path.join(tmp, "dockerd.log"), "wb")
    p = subprocess.Popen([dockerd, "--storage-driver=vfs", "--iptables=false", "--bridge=none"],
                         stdout=log, stderr=log, start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline:
        if p.poll() is not None:
            break
        if daemon_up(docker):
            return p
        time.sleep(0.5)
    with open(os.path.join(tmp, "dockerd.log"), errors="replace") as f:
        tail = f.read()[-2000:]
    if p.poll() is None:
        p.terminate()
    fail("dockerd cannot start here (dockerd --storage-driver=vfs --iptables=false --bridge=none):\n" + tail)


def ensure_base(docker, tmp):
    if run([docker, "image", "inspect", BASE], check=False).returncode == 0:
        print("base image %s: cached" % BASE)
        return
    if not shutil.which("debootstrap") and not os.path.exists("/usr/sbin/debootstrap"):
        fail("%s is missing and debootstrap is not installed (scripts/deps.sh test installs it)" % BASE)
    t0 = time.monotonic()
    root = os.path.join(tmp, "rootfs")
    run(["debootstrap", "--variant=minbase", "bookworm", root, MIRROR], timeout=1200)
    with open(os.path.join(root, "etc", "apt", "sources.list"), "w") as f:
        f.write("deb %s bookworm main\ndeb %s bookworm-updates main\n"
                "deb http://deb.debian.org/debian-security bookworm-security main\n" % (MIRROR, MIRROR))
    tar = subprocess.Popen(["tar", "-C", root, "-c", "."], stdout=subprocess.PIPE)
    imp = subprocess.run([docker, "import", "-c", "ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
                          "-c", 'CMD ["bash"]', "-", BASE], stdin=tar.stdout, capture_output=True, text=True)
    tar.wait()
    if imp.returncode != 0:
        fail("docker import of the debootstrap tree: " + imp.stderr[-1000:])
    shutil.rmtree(root, ignore_errors=True)
    print("base image %s: made with debootstrap in %.0f s" % (BASE, time.monotonic() - t0))


def context_tar(src, path):
    """The checkout's files (tracked and untracked-not-ignored: what a fresh clone plus the
    working tree's edits holds), never build folders."""
    r = subprocess.run(["git", "-C", src, "ls-files", "-co", "--exclude-standard", "-z"], capture_output=True)
    if r.returncode != 0:
        fail("the source folder is not a git checkout: %s" % src)
    names = [n for n in r.stdout.decode().split("\0") if n and os.path.lexists(os.path.join(src, n))]
    lst = os.path.join(os.path.dirname(path), "files.lst")
    with open(lst, "w") as f:
        f.write("\0".join(names))
    run(["tar", "-C", src, "--null", "-T", lst, "-cf", path])


def build(docker, ctx, dockerfile, tag):
    # BuildKit (the Dockerfile's ccache mount needs it); its `--network host` lets apt-get
    # reach Debian's mirror; --pull=false: debian:12 is the local image, never a registry's.
    cmd = [docker, "build", "--network", "host", "--pull=false", "--progress", "plain", "-f", dockerfile, "-t", tag]
    with open(ctx, "rb") as f:
        r = subprocess.run(cmd + ["-"], stdin=f, capture_output=True, text=True, timeout=2400,
                           env=dict(os.environ, DOCKER_BUILDKIT="1"))
    if r.returncode != 0:
        fail("docker build -f %s: exit %d\n%s\n%s" % (dockerfile, r.returncode, r.stdout[-2000:], r.stderr[-4000:]))


def nginx_conf(src, listen, upstream):
    """docker/nginx.conf with only its "# test: listen/upstream" lines moved to 127.0.0.1
    ports (host networking), plus the `user` line docker/nginx.Dockerfile adds."""
    with open(os.path.join(src, "docker", "nginx.conf")) as f:
        text = f.read()
    out = ["user www-data;"]
    for line in text.splitlines():
        m = re.search(r"#\s*test:\s*(listen|upstream)$", line)
        if m:
            indent = line[:len(line) - len(line.lstrip())]
            line = indent + ("listen 127.0.0.1:%d;" % listen if m.group(1) == "listen"
                             else "server 127.0.0.1:%d;" % upstream)
        out.append(line)
    return "\n".join(out) + "\n"


def local_hashes(cli, job, out_dir):
    r = subprocess.run([cli, "bake", job, "--out", out_dir, "--threads", "2"], capture_output=True, text=True,
                       timeout=600)
    if r.returncode != 0:
        fail("local bake failed (%d): %s" % (r.returncode, r.stderr[-2000:]))
    got = {}
    for root, _, files in os.walk(out_dir):
        for f in files:
            rel = os.path.relpath(os.path.join(root, f), out_dir)
            with open(os.path.join(root, f), "rb") as fh:
                got[rel] = hashlib.sha256(fh.read()).hexdigest()
    return got


def start_front(docker, src, tmp, image, nginx_image, names):
    """Runs procbaked and nginx in front of it (host network, 127.0.0.1) with the options
    docker/README.md documents; waits for /healthz through nginx and returns the front
    (ends the test when it never answers)."""
    tokens = os.path.join(tmp, "tokens.txt")
    with open(tokens, "w") as f:
        f.write("%s alice\n" % common.TOKENS["alice"])
    os.chmod(tokens, 0o644)
    port_d, port_n = common.free_port(), common.free_port()
    seccomp = os.path.join(src, "docker", "seccomp-bwrap.json")
    # The options docker/README.md documents; no --privileged, every capability dropped.
    run([docker, "run", "-d", "--pull=never", "--name", names[0], "--network", "host", "--read-only", "--tmpfs", "/tmp",
         "--cap-drop", "ALL", "--security-opt", "no-new-privileges:true",
         "--security-opt", "seccomp=" + seccomp, "--security-opt", "systempaths=unconfined",
         "-v", tokens + ":/run/secrets/procbake_tokens:ro", image,
         "procbaked", "--listen", "127.0.0.1:%d" % port_d, "--data", "/data",
         "--tokens", "/run/secrets/procbake_tokens"])
    conf = os.path.join(tmp, "nginx.conf")
    with open(conf, "w") as f:
        f.write(nginx_conf(src, port_n, port_d))
    os.chmod(conf, 0o644)
    run([docker, "run", "-d", "--pull=never", "--name", names[1], "--network", "host",
         "-v", conf + ":/etc/nginx/nginx.conf:ro", nginx_image])

    front = type("Front", (), {"port": port_n})()
    deadline, st = time.time() + 60, None
    while time.time() < deadline:
        try:
            st, _, _ = common.request(front, "GET", "/healthz", timeout=2)
            if st == 200:
                break
        except OSError:
            pass
        time.sleep(0.3)
    c.check(st == 200, "procbaked answers /healthz through nginx (127.0.0.1:%d): %s" % (port_n, st))
    if st != 200:
        for n in names:
            print(run([docker, "logs", n], check=False).stderr[-2000:])
        c.done()
    return front


def sample_matches_local(cli, src, tmp, front):
    """The sample job through nginx, as a client would send it: every artifact downloads
    with its listed sha256 and equals the local bake's; POV-Ray verification passes."""
    sample = os.path.join(src, "scripts", "sample")
    with open(os.path.join(sample, "job.json"), "rb") as f:
        job = f.read()
    images = {}
    for part in ("texture", "heightfield", "labels"):  # the images the job names
        name = json.loads(job).get(part)
        if name:
            with open(os.path.join(sample, name), "rb") as f:
                images[part] = f.read()
    tok = common.TOKENS["alice"]
    t2 = time.monotonic()
    st, _, body = common.submit(front, job, images, token=tok)
    c.check(st == 202, "sample job accepted through nginx: %s %s" % (st, body))
    if st != 202:
        c.done()
    j = common.wait_state(front, body["id"], token=tok, timeout=600)
    c.check(j["state"] == "succeeded", "sample job succeeded in the container: %s %s" % (j["state"], j.get("error")))
    print("sample job in the container: %.1f s" % (time.monotonic() - t2))
    st, _, lst = common.request(front, "GET", "/v1/jobs/%s/artifacts" % body["id"], token=tok)
    arts = json.loads(lst)["artifacts"]

    want = local_hashes(cli, os.path.join(sample, "job.json"), os.path.join(tmp, "local"))
    compared = 0
    report = None
    for a in arts:
        st, hd, data = common.request(front, "GET", a["url"], token=tok, timeout=60)
        h = hashlib.sha256(data).hexdigest()
        c.check(st == 200 and h == a["sha256"], "%s downloads with its listed sha256" % a["name"])
        if a["name"] == "report.json":
            report = json.loads(data)
        if a["name"] in SKIP or re.match(r"(.*/)?verify.*\.png$", a["name"]):
            continue
        c.check(a["name"] in want, "%s is also an artifact of the local bake" % a["name"])
        if a["name"] in want:
            c.check(h == want[a["name"]], "%s: sha256 in the container %s = local bake %s"
                    % (a["name"], h[:16], want[a["name"]][:16]))
            compared += 1
    local_only = sorted(set(want) - {a["name"] for a in arts} - SKIP)
    c.check(not local_only, "every artifact of the local bake came from the container too: %s" % local_only)
    c.check(compared >= 10, "%d artifacts compared by sha256 (the sample has more than 10)" % compared)
    v = (report or {}).get("verify", {})
    c.check(v.get("status") == "passed", "POV-Ray verification inside the container: %s" % json.dumps(v)[:600])
    print("container: %d artifacts equal to the local bake, verify %s" % (compared, v.get("status")))


def clear_leftovers(docker):
    """What an earlier run that was killed before its `finally` left behind (its containers,
    images and their layers: vfs copies every layer whole, so a long-lived machine's disk
    fills), and the build cache beyond its bound. Only this test's own names."""
    q = subprocess.run([docker, "ps", "-aq", "--filter", "name=procbake-test-"], capture_output=True, text=True,
                       timeout=120)
    for cid in q.stdout.split():
        subprocess.run([docker, "rm", "-f", "-v", cid], capture_output=True, timeout=120)
    for ref in ("procbake-test", "procbake-nginx-test"):
        q = subprocess.run([docker, "images", "-q", ref], capture_output=True, text=True, timeout=120)
        for iid in sorted(set(q.stdout.split())):
            subprocess.run([docker, "rmi", "-f", iid], capture_output=True, timeout=300)
    subprocess.run([docker, "image", "prune", "-f"], capture_output=True, timeout=300)
    subprocess.run([docker, "builder", "prune", "-f", "--keep-storage", "12GB"], capture_output=True, timeout=300)


def main():
    cli, src = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    docker = docker_cli()
    if not docker:
        fail("no docker client (scripts/deps.sh test installs docker.io)")
    tmp = tempfile.mkdtemp(prefix="procbake-container-")
    os.chmod(tmp, 0o755)
    tag = "pid%d" % os.getpid()
    image, nginx_image = "procbake-test:" + tag, "procbake-nginx-test:" + tag
    names = ["procbake-test-daemon-" + tag, "procbake-test-nginx-" + tag]
    dockerd = None
    try:
        if not daemon_up(docker):
            dockerd = start_dockerd(docker, tmp)
            print("dockerd started by the test")
        clear_leftovers(docker)
        ensure_base(docker, tmp)

        ctx = os.path.join(tmp, "context.tar")
        context_tar(src, ctx)
        t0 = time.monotonic()
        build(docker, ctx, "docker/Dockerfile", image)
        t_build = time.monotonic() - t0
        t1 = time.monotonic()
        build(docker, ctx, "docker/nginx.Dockerfile", nginx_image)
        print("image build: procbake %.0f s, nginx %.0f s" % (t_build, time.monotonic() - t1))

        front = start_front(docker, src, tmp, image, nginx_image, names)
        sample_matches_local(cli, src, tmp, front)
    finally:
        for n in names:
            subprocess.run([docker, "rm", "-f", "-v", n], capture_output=True, timeout=120)
        for im in (image, nginx_image):
            subprocess.run([docker, "rmi", "-f", im], capture_output=True, timeout=300)
        # BuildKit's cache (apt layers, the ccache mount) speeds up the next run; bounded.
        subprocess.run([docker, "builder", "prune", "-f", "--keep-storage", "12GB"], capture_output=True, timeout=300)
        if dockerd:
            dockerd.terminate()
            try:
                dockerd.wait(60)
            except subprocess.TimeoutExpired:
                dockerd.kill()
        shutil.rmtree(tmp, ignore_errors=True)
    c.done()


if __name__ == "__main__":
    main()
