#!/usr/bin/env python3
"""Size rule of issue 12: no source file over 700 lines, no function over 120 lines.

Checks every tracked C++ (.cpp .h .cc .hpp), Python (.py) and JavaScript (.js .mjs)
file of the tree, prints one line per violation and exits 1 when there is any (0 when
there is none). Dependency-free: Python functions come from the ast module; C++ and
JavaScript functions from a brace scanner that first blanks comments, string, character,
raw-string and template literals, then classifies each '{' by the text in front of it
(namespace/class scope, function body, or any other block). A function's length runs
from the line of its opening brace to the line of its closing brace; a lambda or a
nested function counts as part of the function around it.

    scripts/code_size.py [--root DIR] [--max-file N] [--max-function N] [FILE ...]
"""
import argparse
import ast
import re
import subprocess
import sys
from pathlib import Path

MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 120

CPP_SUFFIXES = {".cpp", ".h", ".cc", ".hpp"}
JS_SUFFIXES = {".js", ".mjs"}
PY_SUFFIXES = {".py"}

# Files exempt from the rule. Only data tables and generated files belong here; each
# entry says why. Code that is merely long is split, never listed.
ALLOW = {
    # (none today: every tracked source is hand-written code)
}


def blank_literals(text, js=False):
    """Returns text of the same length and line structure with comments and the bodies
    of string, character, raw-string (C++) and template (JS) literals replaced by
    spaces, so braces inside them are not seen. Newlines are kept."""
    out = list(text)
    i, n = 0, len(text)

    def blank(a, b):
        for k in range(a, b):
            if out[k] != "\n":
                out[k] = " "

    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            blank(i, j)
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            blank(i, j)
            i = j
        elif not js and c == '"' and _raw_prefix(text, i):
            m = re.compile(r'"([^ ()\\\t\n]{0,16})\(').match(text, i)
            if not m:
                i += 1
                continue
            end = text.find(")" + m.group(1) + '"', m.end())
            end = n if end < 0 else end + len(m.group(1)) + 2
            blank(i + 1, end - 1)
            i = end
        elif c in "\"'" or (js and c == "`"):
            if c == "'" and not js and i > 0 and text[i - 1].isalnum() and \
                    i + 1 < n and text[i + 1].isalnum() and _in_number(text, i):
                i += 1  # C++14 digit separator: 1'000'000
                continue
            j = i + 1
            while j < n and text[j] != c:
                if text[j] == "\\":
                    j += 1
                elif text[j] == "\n" and c != "`":
                    break  # unterminated: stop at the line's end
                j += 1
            blank(i + 1, min(j, n))
            i = j + 1
        elif js and c == "/" and _starts_regex(text, i):
            j = i + 1
            in_class = False
            while j < n and text[j] != "\n":
                if text[j] == "\\":
                    j += 1
                elif text[j] == "[":
                    in_class = True
                elif text[j] == "]":
                    in_class = False
                elif text[j] == "/" and not in_class:
                    break
                j += 1
            blank(i + 1, min(j, n))
            i = j + 1
        else:
            i += 1
    return "".join(out)


def _raw_prefix(text, i):
    """True when the '"' at i opens a C++ raw string (R"…(, u8R"…(, LR"…( …)."""
    k = i - 1
    if k < 0 or text[k] != "R":
        return False
    k -= 1
    while k >= 0 and text[k] in "u8LU":
        k -= 1
    return k < 0 or not (text[k].isalnum() or text[k] == "_")


def _in_number(text, i):
    """True when the "'" at i sits inside a numeric literal (a digit separator)."""
    k = i - 1
    while k >= 0 and (text[k].isalnum() or text[k] in "'."):
        k -= 1
    return text[k + 1].isdigit()


def _starts_regex(text, i):
    """JS: a '/' starts a regular-expression literal when it cannot be a division."""
    if text.startswith("//", i) or text.startswith("/*", i):
        return False
    k = i - 1
    while k >= 0 and text[k] in " \t\n":
        k -= 1
    if k < 0:
        return True
    if text[k] in "(,=:[!&|?{};+-*%<>~^":
        return True
    word = re.search(r"(\w+)$", text[: k + 1])
    return bool(word) and word.group(1) in {"return", "typeof", "case", "in", "of"}


SCOPE_RE = re.compile(
    r"^(template\s*<.*>\s*)?(export\s+)?((inline\s+)?namespace\b|extern\s*\"|"
    r"(typedef\s+)?(class|struct|union|enum)\b)", re.S)
# The tail of a function header after its parameter list: cv/ref qualifiers, noexcept,
# override/final, mutable, attributes, a trailing return type, a requires clause.
FUNC_TAIL_RE = re.compile(
    r"\)\s*((const|volatile|noexcept(\s*\([^()]*\))?|override|final|mutable|&&?|"
    r"\[\[[^\]]*\]\]|->[^;{}]*|requires[^;{}]*|try)\s*)*$", re.S)
CTOR_INIT_RE = re.compile(r"\)\s*(noexcept\s*)?:(?!:)")
JS_FUNC_RE = re.compile(r"(=>|\)|\bfunction\s*\*?\s*\w*\s*\([^)]*\))\s*$")


def _paren_depth_ok(header):
    """True when the header's parentheses balance (so its last ')' closes a list)."""
    depth = 0
    for ch in header:
        depth += ch == "("
        depth -= ch == ")"
        if depth < 0:
            return False
    return depth == 0


def classify(header, js=False):
    """'scope' (namespace, class, struct, enum, extern "C"), 'function' or 'block'
    for the '{' that follows header (the code since the last ';', '{' or '}')."""
    h = header.strip()
    if js:
        if re.match(r"^(export\s+)?(default\s+)?class\b", h) or re.search(r"=\s*class\b", h):
            return "scope"
        if re.search(r"^(else|try|finally|do)$", h) or re.match(r"^(if|for|while|switch|catch)\b", h):
            return "block"
        return "function" if JS_FUNC_RE.search(h) else "block"
    if SCOPE_RE.match(h) and not FUNC_TAIL_RE.search(h):
        return "scope"
    if re.match(r"^(if|for|while|switch|catch|else|do|return)\b", h):
        return "block"
    if _paren_depth_ok(h) and FUNC_TAIL_RE.search(h):
        return "function"
    if _paren_depth_ok(h) and CTOR_INIT_RE.search(h) and h[-1:] in ")}":
        return "function"  # after the last member initialiser; "v{" before it is a block
    if re.search(r"\]\s*$", h) and re.search(r"[=(,]\s*\[[^\[\]]*\]\s*$|^\[[^\[\]]*\]\s*$", h):
        return "function"  # a lambda without parameter list: [&] { … }
    return "block"


def brace_functions(text, js=False):
    """(name, first line, last line) of every outermost function body in C++ or JS
    text whose literals and comments are already blanked. A '{' is classified by its
    header: the code since the last ';', '{' or '}' at the same scope, where a braced
    initialiser ("v{b}", "= {1, 2}") does not end the header it stands in."""
    code = text if js else _blank_preprocessor(text)
    stack = []  # (kind, start offset, name, header start to restore)
    found = []
    hstart = 0
    depth_in_function = 0
    for i, ch in enumerate(code):
        if ch == "{":
            if depth_in_function:
                depth_in_function += 1
                continue
            header = code[hstart:i]
            kind = classify(header, js)
            stack.append((kind, i, _function_name(header) if kind == "function" else "", hstart))
            depth_in_function = 1 if kind == "function" else 0
            hstart = i + 1
        elif ch == "}":
            if depth_in_function > 1:
                depth_in_function -= 1
                continue
            if not stack:
                continue
            kind, start, name, saved = stack.pop()
            depth_in_function = 0
            if kind == "function":
                found.append((name, text.count("\n", 0, start) + 1, text.count("\n", 0, i) + 1))
            hstart = saved if kind == "block" else i + 1
        elif ch == ";" and not depth_in_function:
            hstart = i + 1
    return found


def _blank_preprocessor(text):
    """Blanks preprocessor directives (with their line continuations)."""
    out = []
    cont = False
    for line in text.split("\n"):
        if cont or line.lstrip().startswith("#"):
            cont = line.endswith("\\")
            out.append(" " * len(line))
        else:
            out.append(line)
    return "\n".join(out)


def _function_name(header):
    """A readable name for a function header: the variable a lambda or arrow function is
    assigned to, a constructor's name before its initialiser list, or the identifier
    before the parameter list; 'lambda' for an anonymous one."""
    h = " ".join(header.split())
    assigned = re.search(r"(\w+)\s*=\s*(async\s*)?(\[|\(|\w+\s*=>|function\b)", h)
    if assigned:
        return assigned.group(1)
    init = CTOR_INIT_RE.search(h)
    if init:
        h = h[: init.start() + 1]
    m = re.search(r"([~\w:<>]+)\s*\((?:[^()]|\([^()]*\))*\)\s*(?:[^()]*)$", h)
    if m:
        return m.group(1)
    return "lambda" if "[" in h else h[-40:]


def python_functions(text):
    """(name, first line, last line) of every function and method in Python text, and
    of every compound statement at module level (a script's body is a function too)."""
    found = []
    tree = ast.parse(text)
    compound = (ast.If, ast.For, ast.While, ast.With, ast.Try)
    for node in tree.body:
        if isinstance(node, compound):
            found.append(("module-level " + type(node).__name__.lower(), node.lineno, node.end_lineno))
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            found.append((node.name, first, node.end_lineno))
    return found


def functions_of(path, text):
    suffix = path.suffix
    if suffix in PY_SUFFIXES:
        return python_functions(text)
    js = suffix in JS_SUFFIXES
    return brace_functions(blank_literals(text, js=js), js=js)


def tracked_sources(root):
    out = subprocess.run(["git", "ls-files"], cwd=root, capture_output=True, text=True, check=True)
    suffixes = CPP_SUFFIXES | JS_SUFFIXES | PY_SUFFIXES
    return [p for p in out.stdout.splitlines() if Path(p).suffix in suffixes]


def check(root, files, max_file, max_function):
    problems = []
    for rel in files:
        if rel in ALLOW:
            continue
        path = Path(root) / rel
        text = path.read_text(encoding="utf-8", errors="replace")
        lines = text.count("\n") + (0 if text.endswith("\n") or not text else 1)
        if lines > max_file:
            problems.append(f"{rel}: {lines} lines (file limit {max_file})")
        try:
            funcs = functions_of(path, text)
        except SyntaxError as err:
            problems.append(f"{rel}:{err.lineno}: cannot parse: {err.msg}")
            continue
        for name, first, last in sorted(funcs, key=lambda f: f[1]):
            length = last - first + 1
            if length > max_function:
                problems.append(f"{rel}:{first}: {name} is {length} lines (function limit {max_function})")
    return problems


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=str(Path(__file__).resolve().parent.parent))
    ap.add_argument("--max-file", type=int, default=MAX_FILE_LINES)
    ap.add_argument("--max-function", type=int, default=MAX_FUNCTION_LINES)
    ap.add_argument("--list", action="store_true", help="print every function found, with its length")
    ap.add_argument("files", nargs="*", help="files relative to --root (default: every tracked source)")
    args = ap.parse_args()
    files = args.files or tracked_sources(args.root)
    if args.list:
        for rel in files:
            path = Path(args.root) / rel
            for name, first, last in functions_of(path, path.read_text(encoding="utf-8")):
                print(f"{rel}:{first}-{last}: {name} ({last - first + 1} lines)")
        return 0
    problems = check(args.root, files, args.max_file, args.max_function)
    for p in problems:
        print("code_size: " + p)
    print(f"code_size: {len(files)} files checked, {len(problems)} over the limits "
          f"({args.max_file} lines a file, {args.max_function} a function)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
