"""The Blender add-on against a real procbaked on 127.0.0.1: Debian's Blender runs
headless (blender_inside.py), installs the add-on zip, bakes the bundled sample through the
panel's operator, checks images and node tree, renders the rebuilt material with Cycles and
compares it with the bake. Exit 77 (CTest: skipped) when blender is not installed.
usage: blender_test.py PROCBAKED SOURCE_DIR"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "service"))
import common  # noqa: E402


def main():
    procbaked, src = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    blender = shutil.which("blender")
    if not blender:
        print("SKIP: blender is not installed (scripts/deps.sh test installs it)")
        sys.exit(77)
    tmp = tempfile.mkdtemp(prefix="procbake-blender-")
    d = None
    try:
        addon = os.path.join(tmp, "procbake_blender.zip")
        with zipfile.ZipFile(addon, "w") as z:
            root = os.path.join(src, "clients", "blender")
            for base, _, files in os.walk(os.path.join(root, "procbake_blender")):
                for f in files:
                    if f.endswith(".py"):
                        p = os.path.join(base, f)
                        z.write(p, os.path.relpath(p, root))
        data = os.path.join(tmp, "data")
        os.makedirs(data)
        d = common.Daemon(procbaked, data, auth=True, args=["--workers", "1"]).start()
        args = {"zip": addon, "server": d.url, "token": common.TOKENS["alice"],
                "downloads": os.path.join(tmp, "downloads"),
                "texture": os.path.join(src, "scripts", "sample", "texture.png"),
                "job": os.path.join(src, "scripts", "sample", "job.json"),
                "result": os.path.join(tmp, "result.json"), "timeout": 150}
        with open(os.path.join(tmp, "args.json"), "w") as f:
            json.dump(args, f)
        # Blender embeds the system Python and finds its home through PATH: a pyenv (or
        # virtualenv) interpreter first on PATH would hide Debian's numpy from it.
        env = {k: v for k, v in os.environ.items() if not k.startswith(("PYENV", "PYTHON", "VIRTUAL_ENV"))}
        env["PATH"] = os.pathsep.join(p for p in os.environ.get("PATH", "").split(os.pathsep)
                                      if ".pyenv" not in p and "virtualenv" not in p and "/venv" not in p)
        env.update(BLENDER_USER_CONFIG=os.path.join(tmp, "bconfig"), BLENDER_USER_SCRIPTS=os.path.join(tmp, "bscripts"),
                   HOME=tmp)
        r = subprocess.run([blender, "-b", "--factory-startup", "-noaudio", "--python-exit-code", "3",
                            "-P", os.path.join(here, "blender_inside.py"), "--", os.path.join(tmp, "args.json")],
                           capture_output=True, text=True, timeout=560, env=env)
        try:
            with open(args["result"]) as f:
                res = json.load(f)
        except (OSError, ValueError):
            print(r.stdout[-4000:], r.stderr[-4000:])
            print("FAIL: blender wrote no result (exit %d)" % r.returncode)
            sys.exit(1)
        for k in ("submit_operator_s", "bake_wall_s", "apply_ticks", "apply_max_tick_s", "apply_steps_ms", "render_s", "group_nodes", "max_vs_png16", "rmse_vs_png16",
                  "max_vs_exr", "rmse_vs_exr", "max_all_pixels_vs_png16", "worst_pixel_png16"):
            if k in res:
                print("blender: %s = %s" % (k, res[k]))
        for f in res["failures"]:
            print("FAIL", f)
        if res["failures"]:
            print(r.stdout[-3000:])
        print("blender_test: %d checks passed, %d failed" % (len(res["checks"]), len(res["failures"])))
        sys.exit(1 if res["failures"] else 0)
    finally:
        if d:
            d.stop()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
