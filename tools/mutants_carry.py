#!/usr/bin/env python3
"""Carry cargo-mutants outcomes over code that moved (docs/TESTING.md, "The mutation check").

`cargo mutants --iterate` skips the mutants an earlier run caught, but it knows a mutant by its
name, which holds its line and column: a test added above it, or a fix a few lines up, renames
it and the whole file is tested again. This script matches mutants by what they change instead:
the file, the function, the replacement and the changed lines of the diff (no line numbers).

    cargo mutants --list --json --diff > /tmp/now.json
    python3 tools/mutants_carry.py --now /tmp/now.json --out mutants.out old1/mutants.out ...
    cargo mutants --in-place --iterate ...      # tests only what no earlier run caught

It writes `OUT/previously_caught.txt` (the names, in today's tree, of the mutants whose last
outcome in the earlier outputs is caught or unviable) and prints how many are carried over,
were missed before, or are new. A mutant whose change appears more than once in one function is
carried only if every earlier outcome of that change was caught. Outcomes carry over only where
the tests that caught them still exist: a run after tests were removed must start afresh.
"""

import argparse
import json
import os
import sys
from collections import Counter, defaultdict

CAUGHT = ("CaughtMutant", "Unviable")


def change_key(file, function, replacement, diff):
    """What a mutant changes, without line numbers: its file, function, replacement, lines."""
    changed = tuple(
        line.rstrip()
        for line in diff.splitlines()
        if line[:1] in "+-" and not line.startswith(("---", "+++"))
    )
    return (file, function, replacement, changed)


def function_name(mutant):
    return (mutant.get("function") or {}).get("function_name")


def earlier_outcomes(dirs):
    """Every earlier outcome with a diff on disk, by change key, oldest run first."""
    runs = []
    for d in dirs:
        path = os.path.join(d, "outcomes.json")
        if not os.path.isfile(path):
            sys.exit(f"{d}: no outcomes.json (give the mutants.out directory of a run)")
        with open(path) as f:
            runs.append((d, json.load(f)))
    runs.sort(key=lambda run: run[1]["start_time"])
    by_key = defaultdict(list)
    for d, run in runs:
        for outcome in run["outcomes"]:
            scenario = outcome["scenario"]
            diff_path = outcome.get("diff_path")
            if not isinstance(scenario, dict) or "Mutant" not in scenario or not diff_path:
                continue
            full = os.path.join(d, diff_path)
            if not os.path.isfile(full):
                continue
            m = scenario["Mutant"]
            with open(full) as f:
                key = change_key(m["file"], function_name(m), m["replacement"], f.read())
            by_key[key].append(outcome["summary"])
    return by_key


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--now", required=True, help="`cargo mutants --list --json --diff` output")
    p.add_argument("--out", required=True, help="the mutants.out directory to write into")
    p.add_argument("earlier", nargs="+", help="mutants.out directories of earlier runs")
    args = p.parse_args()

    before = earlier_outcomes(args.earlier)
    with open(args.now) as f:
        now = json.load(f)
    names_by_key = defaultdict(list)
    for m in now:
        key = change_key(m["file"], function_name(m), m["replacement"], m["diff"])
        names_by_key[key].append(m["name"])

    carried, counts = [], Counter()
    for key, names in names_by_key.items():
        history = before.get(key)
        if not history:
            counts["new"] += len(names)
        elif (len(names) == 1 and history[-1] in CAUGHT) or all(h in CAUGHT for h in history):
            counts["carried"] += len(names)
            carried += names
        else:
            counts["missed before"] += len(names)

    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "previously_caught.txt"), "w") as f:
        f.write("".join(name + "\n" for name in sorted(carried)))
    print(json.dumps({"mutants": len(now), **counts}))


if __name__ == "__main__":
    main()
