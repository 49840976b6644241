#!/usr/bin/env python3
"""Lists the longest Rust functions (lines from `fn` to its closing brace), longest first.

Usage: python3 tools/longest_fns.py [N] [DIR...]   (default: 15 longest under src crates firmware_sim/src)
Comments and strings are skipped when matching braces; test modules are included unless --no-tests.
"""
import os, re, sys

FN = re.compile(r'^\s*(?:pub(?:\([^)]*\))?\s+)?(?:const\s+)?(?:async\s+)?(?:unsafe\s+)?fn\s+(\w+)')

def strip(line, state):
    """The line without comments and string contents; state carries block comments and strings."""
    out, i = [], 0
    while i < len(line):
        c = line[i]
        if state['block']:
            if line.startswith('*/', i): state['block'] = False; i += 2
            else: i += 1
            continue
        if state['str']:
            if c == '\\': i += 2; continue
            if c == '"': state['str'] = False
            i += 1; continue
        if line.startswith('//', i): break
        if line.startswith('/*', i): state['block'] = True; i += 2; continue
        if c == '"': state['str'] = True; i += 1; continue
        if c == "'" and re.match(r"'(\\.|[^\\'])'", line[i:]):
            i += len(re.match(r"'(\\.|[^\\'])'", line[i:]).group(0)); continue
        out.append(c); i += 1
    return ''.join(out)

def functions(path, skip_tests):
    lines = open(path, encoding='utf-8').read().split('\n')
    state = {'block': False, 'str': False}
    clean = [strip(l, state) for l in lines]
    test_from = None
    if skip_tests:
        for k, l in enumerate(lines):
            if l.strip() == '#[cfg(test)]':
                test_from = k; break
    found = []
    for k, l in enumerate(clean):
        if test_from is not None and k >= test_from: break
        m = FN.match(l)
        if not m: continue
        depth, opened = 0, False
        for j in range(k, len(clean)):
            for ch in clean[j]:
                if ch == '{': depth += 1; opened = True
                elif ch == '}': depth -= 1
                elif ch == ';' and not opened and depth == 0: break
            else:
                if opened and depth == 0:
                    found.append((j - k + 1, f'{path}:{k + 1}', m.group(1))); break
                continue
            break
    return found

def main():
    args = [a for a in sys.argv[1:] if a != '--no-tests']
    n = int(args.pop(0)) if args and args[0].isdigit() else 15
    roots = args or ['src', 'crates', 'firmware_sim/src']
    found = []
    for root in roots:
        for d, _, files in os.walk(root):
            for f in files:
                if f.endswith('.rs'):
                    found += functions(os.path.join(d, f), '--no-tests' in sys.argv)
    for length, where, name in sorted(found, reverse=True)[:n]:
        print(f'{length:5}  {name:32} {where}')

main()
