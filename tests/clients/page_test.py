"""Starts procbaked on 127.0.0.1 and runs the browser test of the tuning page
(page_test.mjs: headless Debian chromium through playwright-core from
tests/clients/node_modules, installed by scripts/clients_node.sh).
Exit 77 (skipped) when chromium, node or the npm package is missing.
usage: page_test.py PROCBAKED SOURCE_DIR"""
import os
import shutil
import subprocess
import sys

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
import common  # noqa: E402


def main():
    procbaked, src = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    chromium = os.environ.get("CHROMIUM", "/usr/bin/chromium")
    node = shutil.which("node")
    if not os.path.exists(chromium) or not node:
        print("SKIP: chromium or node is not installed (scripts/deps.sh test installs them)")
        sys.exit(77)
    if not os.path.exists(os.path.join(here, "node_modules", "playwright-core", "package.json")):
        r = subprocess.run([os.path.join(src, "scripts", "clients_node.sh")], timeout=180)
        if r.returncode != 0:
            print("SKIP: playwright-core could not be installed (scripts/clients_node.sh)")
            sys.exit(77)
    tmp = common.tmpdir("procbake-page-")
    d = None
    try:
        data = os.path.join(tmp, "data")
        os.makedirs(data)
        d = common.Daemon(procbaked, data, auth=True).start()
        env = dict(os.environ, HOME=tmp, CHROMIUM=chromium)
        # Screenshots stay beside the test's working folder (CTest: build/tests/page_screens).
        shots = os.path.abspath("page_screens")
        r = subprocess.run([node, os.path.join(here, "page_test.mjs"), d.url, common.TOKENS["alice"], shots],
                           timeout=240, env=env, cwd=here)
        sys.exit(r.returncode)
    finally:
        if d:
            d.stop()
        common.cleanup(tmp)


if __name__ == "__main__":
    main()
