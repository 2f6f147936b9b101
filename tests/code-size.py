#!/usr/bin/env python3
"""hil-sim's source kept by concern (issue 35): no file in hil-sim/src over 500 lines, and no
function over 80 lines outside the unit tests (`tests.rs` files and `#[cfg(test)]` items).
Prints each one over and exits 1; `python3 tests/code-size.py [SRC] [--list]` (--list: every
function of 60 lines or more, longest first). A function is counted from its `fn` line to its
closing brace, braces in strings, characters and comments left out."""
import os, re, sys

MAX_FILE_LINES, MAX_FN_LINES = 500, 80
FN = re.compile(r'\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?fn\s+(\w+)')


def code(line):
    """The line without its string and character literals and its comment."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split('//')[0]


def item_end(lines, i):
    """The index of the line that closes the item starting at line i (its first brace's match,
    or the line ending in `;` before any brace)."""
    depth, opened = 0, False
    for j in range(i, len(lines)):
        c = code(lines[j])
        depth += c.count('{') - c.count('}')
        opened |= '{' in c
        if (opened and depth <= 0) or (not opened and c.rstrip().endswith(';')):
            return j
    return len(lines) - 1


def functions(lines):
    """(length in lines, name, first line) of each function outside `#[cfg(test)]` items."""
    i = 0
    while i < len(lines):
        if re.match(r'\s*#\[cfg\(test\)\]', lines[i]):
            i = item_end(lines, i + 1) + 1
            continue
        m = FN.match(lines[i])
        if m:
            yield item_end(lines, i) - i + 1, m.group(6), i + 1
        i += 1


def main():
    args = [a for a in sys.argv[1:] if not a.startswith('--')]
    src = args[0] if args else 'hil-sim/src'
    over, listed = [], []
    for root, _, files in sorted(os.walk(src)):
        for f in sorted(files):
            if not f.endswith('.rs'):
                continue
            path = os.path.join(root, f)
            lines = open(path).read().split('\n')
            n = len(lines) - (lines[-1] == '')
            if n > MAX_FILE_LINES:
                over.append(f"{path}: {n} lines (at most {MAX_FILE_LINES})")
            if f == 'tests.rs':
                continue
            for length, name, at in functions(lines):
                listed.append((length, f"{path}:{at} {name}"))
                if length > MAX_FN_LINES:
                    over.append(f"{path}:{at}: fn {name} is {length} lines (at most {MAX_FN_LINES})")
    if '--list' in sys.argv:
        for length, where in sorted(listed, reverse=True):
            if length >= 60:
                print(f"{length:4} {where}")
    for o in over:
        print(o)
    print(f"code size in {src}: {len(over)} over ({len(listed)} functions)")
    sys.exit(1 if over else 0)


main()
