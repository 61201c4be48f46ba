#!/usr/bin/env python3
"""Prints a sweep's rates.csv as the Markdown table docs/study.md uses.

    python3 docs/study/table.py docs/study/ch7-lookahead/rates.csv
"""
import csv
import sys


def pct(x):
    return f"{100 * float(x):.1f}"


def times(r, key):
    if r[f"{key}_median"] == "":
        return "—"
    return f"{float(r[key + '_median']):.2f} [{float(r[key + '_q1']):.2f}, {float(r[key + '_q3']):.2f}]"


def main(path):
    rows = list(csv.DictReader(open(path)))
    cols = list(rows[0].keys())
    keys = cols[1:cols.index("runs")]
    leader = any(r.get("leader_consensus", "") not in ("", None) for r in rows) and "leader_consensus" in cols
    head = keys + ["runs", "completed", "C = 1", "G(0) kept", "no collision", "consensus", "t consensus [s]"]
    if leader:
        head += ["with leader", "t leader [s]"]
    head += ["all", "diverged"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(keys) + "--:|" * (len(head) - len(keys)))
    for r in rows:
        cells = [f"`{r[k]}`" for k in keys] + [r["runs"], pct(r["completed"]), pct(r["connectivity_kept"]),
                                               pct(r["g0_kept"]), pct(r["no_collision"]), pct(r["consensus"]),
                                               times(r, "consensus_time")]
        if leader:
            cells += [pct(r["leader_consensus"]), times(r, "leader_consensus_time")]
        cells += [pct(r["success"]), pct(r["diverged"])]
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1])
