"""`procbake eval perlin X Y Z` against Perlin's reference (tests/reference), bit for bit.
usage: perlin_reference_test.py PROCBAKE_BINARY"""
import os
import random
import struct
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "reference"))
import improved_noise  # noqa: E402


def bits(v):
    return struct.pack("<d", v)


def main():
    exe = sys.argv[1]
    rng = random.Random(2002)
    points = [(0.5, 0.25, 0.75), (3.14, 42.0, 7.0), (-0.3, -12.7, 100.01), (1.0, 2.0, 3.0),
              (255.5, 256.5, -257.25), (1e9 + 0.125, -1e9 + 0.5, 0.3), (2147483000.75, 1.5, -2.25),
              (1e-300, -1e-310, 5e-324)]
    points += [(rng.uniform(-1000, 1000), rng.uniform(-1000, 1000), rng.uniform(-1000, 1000)) for _ in range(40)]
    points += [(rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0) for _ in range(10)]
    failures = 0
    # Many points in one process through --stdin, then a few as arguments.
    lines = "".join(f"{x!r} {y!r} {z!r}\n" for x, y, z in points)
    out = subprocess.run([exe, "eval", "perlin", "--stdin"], input=lines, capture_output=True, text=True)
    got_all = out.stdout.split() if out.returncode == 0 else []
    if len(got_all) != len(points):
        print(f"FAIL eval --stdin: exit {out.returncode}, {len(got_all)} values for {len(points)} points: {out.stderr}")
        failures += 1
    for (x, y, z), got in zip(points, got_all):
        want = improved_noise.noise(x, y, z)
        if bits(float(got)) != bits(want):
            print(f"FAIL --stdin ({x!r}, {y!r}, {z!r}): procbake {got} reference {want!r}")
            failures += 1
    for x, y, z in points[:8]:
        out = subprocess.run([exe, "eval", "perlin", repr(x), repr(y), repr(z)], capture_output=True, text=True)
        if out.returncode != 0:
            print(f"FAIL eval perlin {x!r} {y!r} {z!r}: exit {out.returncode}: {out.stderr.strip()}")
            failures += 1
            continue
        got = float(out.stdout.strip())
        want = improved_noise.noise(x, y, z)
        if bits(got) != bits(want):
            print(f"FAIL ({x!r}, {y!r}, {z!r}): procbake {got!r} reference {want!r}")
            failures += 1
    # 2-D eval is the z = 0 slice.
    for _ in range(10):
        x, y = rng.uniform(-50, 50), rng.uniform(-50, 50)
        out = subprocess.run([exe, "eval", "perlin", repr(x), repr(y)], capture_output=True, text=True)
        got = float(out.stdout.strip())
        if bits(got) != bits(improved_noise.noise(x, y, 0.0)):
            print(f"FAIL 2-D ({x!r}, {y!r}): {got!r}")
            failures += 1
    total = 2 * len(points) + 10 - (len(points) - 8)
    print(f"{total - failures} passed, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
