#!/usr/bin/env python3
"""The module import graph of a crate's src/ (every `crate::...` path outside `#[cfg(test)]
modules), printed, and its cycles: exits 1 if a module imports one that imports it back.
`python3 tests/module-cycles.py hil-sim/src` (issue 12: hil-sim's layout has no cycle)."""
import os, re, sys
src = sys.argv[1]
mods = {}
for root, _, files in os.walk(src):
    for f in files:
        if not f.endswith('.rs') or f in ('main.rs', 'tests.rs'): continue  # tests.rs: a #[cfg(test)] module
        p = os.path.join(root, f); rel = os.path.relpath(p, src)[:-3]
        name = rel.replace('/mod', '').replace('/', '::')
        if name == 'lib': continue
        text = open(p).read()
        i = text.find('#[cfg(test)]\nmod tests')
        if i >= 0: text = text[:i]
        mods[name] = text
graph = {}
for name, text in mods.items():
    deps = set()
    for m in re.finditer(r'crate::([a-z_]+(?:::[a-z_]+)*)', text):
        parts = m.group(1).split('::')
        # longest prefix that is a module
        best = None
        for k in range(len(parts), 0, -1):
            cand = '::'.join(parts[:k])
            if cand in mods: best = cand; break
        if best and best != name: deps.add(best)
    # use crate::x::{a, b::c}
    for m in re.finditer(r'use crate::([a-z_]+)::\{([^}]*)\}', text):
        for item in m.group(2).split(','):
            item = item.strip().split('::')[0]
            cand = m.group(1) + '::' + item
            if cand in mods and cand != name: deps.add(cand)
    graph[name] = deps
def cycles():
    found = set(); stack = []; onstack = set(); idx = {}; low = {}; counter = [0]; sccs = []
    def strong(v):
        idx[v] = low[v] = counter[0]; counter[0] += 1; stack.append(v); onstack.add(v)
        for w in graph.get(v, ()):
            if w not in idx: strong(w); low[v] = min(low[v], low[w])
            elif w in onstack: low[v] = min(low[v], idx[w])
        if low[v] == idx[v]:
            comp = []
            while True:
                w = stack.pop(); onstack.discard(w); comp.append(w)
                if w == v: break
            if len(comp) > 1: sccs.append(comp)
    for v in graph:
        if v not in idx: strong(v)
    return sccs
if "-v" in sys.argv:
    for name in sorted(graph):
        print(f"{name} -> {', '.join(sorted(graph[name]))}")
c = cycles()
print(f"module cycles in {src}: {c if c else 'none'} ({len(graph)} modules)")
sys.exit(1 if c else 0)
