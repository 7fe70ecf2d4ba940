"""scripts/code_size.py finds the functions a reader would count, with the lengths a reader
would count, in C++, JavaScript and Python, and fails the tree when one is over the limit.
The sources below are written here by hand; each expected span was counted on them.

    python3 tests/scripts/code_size_test.py SOURCE_DIR
"""
import os
import subprocess
import sys
import tempfile
from pathlib import Path

src = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[2])
sys.path.insert(0, str(src / "scripts"))
import code_size  # noqa: E402

failures = []


def expect(what, got, want):
    if got != want:
        failures.append(f"{what}: got {got!r}, want {want!r}")


def spans(name, text):
    return [(n, a, b) for n, a, b in code_size.functions_of(Path(name), text)]


def body(n):
    """n lines of statements."""
    return "".join(f"    x += {k};\n" for k in range(n))


# A function whose braces sit on lines 1 and 122 is 122 lines long.
cpp_long = "int f(int x) {\n" + body(119) + "    return x;\n}\n"
expect("C++ function lines", spans("a.cpp", cpp_long), [("f", 1, 122)])

# Braces inside raw strings, strings, char literals and comments are not code; a digit
# separator is not a character literal; #define lines are not code either.
cpp_literals = '''#define OPEN {
const char* k = R"json({"a": [1, {"b": 2}]})json";
const char* s = "}{\\"{";
char c = '{';
long big = 1'000'000;
// } a comment {
/* } { */
int g() {
    return '}';
}
'''
expect("C++ literals are blanked", spans("b.cpp", cpp_literals), [("g", 8, 10)])

# namespace and class scopes hold functions; a constructor's initialiser list with a braced
# member is one function; a namespace-scope lambda and a brace-initialised table are not
# confused; control blocks inside a function are part of it.
cpp_scopes = '''namespace pb {
struct Box : Base {
    int v{0};
    Box(int a, int b) noexcept : Base(a), v{b} {
        if (a) {
            v = 1;
        }
    }
    int get() const override { return v; }
};
const int kTable[] = {1, 2, 3};
const auto twice = [](int x) -> int {
    return 2 * x;
};
enum class Mode : int { a, b };
} // namespace pb
'''
expect("C++ scopes", spans("c.cpp", cpp_scopes),
       [("Box", 4, 8), ("get", 9, 9), ("twice", 12, 14)])

# JavaScript: declarations, arrows and methods; braces inside a regular expression and a
# template literal are not code; an object literal is not a function.
js = '''"use strict";
const conf = { a: 1, b: { c: 2 } };
function one(a) {
  const re = /\\{+/g;
  return `${a}}{`.replace(re, "");
}
const two = (x) => {
  return x / 2;
};
class K {
  three() {
    return 3;
  }
}
'''
expect("JS functions", spans("d.js", js), [("one", 3, 6), ("two", 7, 9), ("three", 11, 13)])

# Python: functions with their decorators, and compound statements at module level.
py = '''import sys

@staticmethod
def f():
    return 1


try:
    f()
finally:
    pass
'''
expect("Python functions", sorted(spans("e.py", py)), [("f", 3, 5), ("module-level try", 8, 11)])


def run_checker(root, *files):
    r = subprocess.run([sys.executable, str(src / "scripts" / "code_size.py"), "--root", root, *files],
                       capture_output=True, text=True, timeout=60)
    return r.returncode, r.stdout


with tempfile.TemporaryDirectory(prefix="pb-code-size-") as tmp:
    Path(tmp, "long.cpp").write_text(cpp_long)
    Path(tmp, "ok.cpp").write_text("int f(int x) {\n" + body(118) + "}\n")  # 120 lines: at the limit
    Path(tmp, "big.py").write_text("x = 1\n" * 701)
    rc, out = run_checker(tmp, "ok.cpp")
    expect("a 120-line function passes", (rc, "0 over the limits" in out), (0, True))
    rc, out = run_checker(tmp, "long.cpp")
    expect("a 122-line function fails", rc, 1)
    expect("the message names file, line, function and length",
           "long.cpp:1: f is 122 lines (function limit 120)" in out, True)
    rc, out = run_checker(tmp, "big.py")
    expect("a 701-line file fails", (rc, "big.py: 701 lines (file limit 700)" in out), (1, True))

for f in failures:
    print("FAIL " + f)
print(f"code_size_test: {len(failures)} failures")
sys.exit(1 if failures else 0)
