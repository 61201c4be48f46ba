#!/usr/bin/env python3
"""Re-makes every table of docs/study.md that follows a link to a sweep's
rates.csv ("[`study/X`](study/X/rates.csv)"), from that file, with
docs/study/table.py. Tables whose columns differ are left and listed.

    python3 docs/study/refresh.py
"""
import io
import os
import re
import sys
from contextlib import redirect_stdout

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, here)
import table  # noqa: E402

path = os.path.join(here, "..", "study.md")
lines = open(path).read().split("\n")
out, i, done, left = [], 0, 0, []
link = re.compile(r"\(study/([^)]+)/rates\.csv\)")
while i < len(lines):
    out.append(lines[i])
    m = link.search(lines[i])
    if m and not lines[i].startswith("|"):
        # the table that follows (after blank lines)
        j = i + 1
        while j < len(lines) and lines[j].strip() == "":
            j += 1
        if j < len(lines) and lines[j].startswith("|"):
            k = j
            while k < len(lines) and lines[k].startswith("|"):
                k += 1
            buf = io.StringIO()
            with redirect_stdout(buf):
                table.main(os.path.join(here, m.group(1), "rates.csv"))
            new = buf.getvalue().rstrip("\n").split("\n")
            if new[0] == lines[j]:
                out.extend(lines[i + 1:j])
                out.extend(new)
                done += 1
                i = k
                continue
            left.append(m.group(1))
    i += 1
open(path, "w").write("\n".join(out))
print(f"{done} tables re-made; left (columns differ): {left}")
