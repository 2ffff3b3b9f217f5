"""A trace of trace.py as a table, one line per control step."""
import json
import sys

import numpy as np

rows = json.load(open(sys.argv[1]))
tp = np.array([r['target'] for r in rows])
rp = np.array([r['robot'] for r in rows])
for i, r in enumerate(rows):
    mv = np.linalg.norm(tp[i, :2] - tp[i-1, :2]) if i else 0
    gap = np.linalg.norm(rp[i, :2] - tp[i, :2])
    flag = 'P' if mv > 5e-4 else '.'
    print(f"{r['t']:3d} {flag} mv={mv*1000:5.1f}mm g_line={r['g_line']:.2f} gear={r['gear']:+.0f} across={r['across']:+.3f} cos={r['cos_head']:+.2f} along={r['along']:+.3f} legs={r['legs']} first={r['first']:3d} aim=({r['aim'][0]:+.2f},{r['aim'][1]:+.2f}) act=({r['u'][0]:+.2f},{r['u'][1]:+.2f}) still={r['still']} best={r['best']} tyaw={tp[i,2]:+.2f} ryaw={rp[i,2]:+.2f} gap={gap:.2f}")
