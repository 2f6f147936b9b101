#!/usr/bin/env python3
"""The documentation's own checks, offline: every relative link and every #anchor in
README.md, docs/ and each crate's (and folder's) README.md resolves, and tests/README.md names
every test file and script.

A link is [text](target) or ![alt](target) outside code (fenced blocks, indented blocks and
`inline code`); http(s) and mailto links are not fetched. An anchor must be the GitHub slug of
a heading of the target file: lower case, punctuation but - and _ dropped, spaces to -, a
repeated heading's slug suffixed -1, -2, ... Exits 1 listing every broken link.

    python3 tests/docs-check.py
"""
import functools
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINK = re.compile(r"!?\[(?:[^\]`]|`[^`]*`)*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
FENCE = re.compile(r"^\s*(```|~~~)")


def pages():
    """The pages checked: the front page, docs/, and every README.md outside target/."""
    found = {ROOT / "README.md"}
    found.update((ROOT / "docs").glob("*.md"))
    for p in ROOT.rglob("README.md"):
        rel = p.relative_to(ROOT).parts
        if not any(part in ("target", ".git", "node_modules") for part in rel):
            found.add(p)
    return sorted(found)


def prose(text):
    """The text's lines outside code blocks (fenced or indented), with their numbers."""
    fenced = False
    for n, line in enumerate(text.split("\n"), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not (fenced or line.startswith("    ") or line.startswith("\t")):
            yield n, line


def blank_code(line):
    """`line` with its inline code blanked to x's, so that its columns stay where they were."""
    return re.sub(r"`[^`]*`", lambda m: "x" * len(m.group(0)), line)


def slug(heading):
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def check_links():
    broken = []
    for page in pages():
        for n, line in prose(page.read_text()):
            for m in LINK.finditer(blank_code(line)):
                start, end = m.span(1)
                target = line[start:end]
                if re.match(r"^[a-z]+:", target):
                    continue
                file_part, _, anchor = target.partition("#")
                dest = (page.parent / file_part).resolve() if file_part else page
                where = f"{page.relative_to(ROOT)}:{n}: ({target})"
                if not dest.exists():
                    broken.append(f"{where}: no such file")
                    continue
                if anchor and dest.suffix == ".md" and anchor not in real_anchors(dest):
                    broken.append(f"{where}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    return broken


@functools.cache
def real_anchors(path):
    """Slugs of `path`'s headings as written (inline code's text kept)."""
    seen, out = {}, set()
    for _, line in prose(path.read_text()):
        m = re.match(r"^(#{1,6})\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        base = slug(m.group(2))
        k = seen.get(base, 0)
        seen[base] = k + 1
        out.add(base if k == 0 else f"{base}-{k}")
    return out


def check_tests_readme():
    """Every script and test file is named in tests/README.md."""
    readme = (ROOT / "tests" / "README.md").read_text()
    files = [p for p in (ROOT / "tests").iterdir() if p.is_file() and p.name != "README.md"]
    files += [p for p in (ROOT / "tests" / "vcan-hil").iterdir() if p.is_file()]
    files += [p for p in ROOT.glob("*/tests/*.rs")]
    files += [p for p in ROOT.glob("firmware/*/tests/*.rs")]
    missing = []
    for p in sorted(files):
        if p.suffix == ".txt" and p.parent.name == "vcan-hil":
            # the guest's module lists, one per kernel: named as a kind
            if "modules-" not in readme:
                missing.append(str(p.relative_to(ROOT)))
            continue
        rel = p.relative_to(ROOT)
        short = rel.relative_to("tests") if rel.parts[0] == "tests" else rel
        # the VM's files are listed by name under vcan-hil/
        names = [str(rel), str(short)] + ([p.name] if p.parent.name == "vcan-hil" else [])
        if not any(f"`{n}" in readme for n in names):
            missing.append(str(rel))
    return [f"tests/README.md does not name {m}" for m in missing]


def main():
    problems = check_links() + check_tests_readme()
    for p in problems:
        print(p)
    n = len(pages())
    if problems:
        print(f"docs-check: {len(problems)} problem(s) in {n} pages")
        return 1
    print(f"docs-check: every link and anchor of {n} pages resolves; tests/README.md names every test file")
    return 0


if __name__ == "__main__":
    sys.exit(main())
