import gzip, json, glob, sys, numpy as np
def rows(d):
    for f in glob.glob(d + "/episodes.jsonl*"):
        op = gzip.open if f.endswith(".gz") else open
        for l in op(f, "rt"):
            if l.strip(): yield json.loads(l)
W = 50
for d in sys.argv[1:]:
    out = {True: [], False: []}
    for r in rows(d):
        rp = np.array(r["robot_path"]); tp = np.array(r["target_path"]); n = len(rp)
        st = np.zeros(n, bool)
        for t in range(0, n - W):
            if np.linalg.norm(rp[t+W]-rp[t]) < 0.15 and np.linalg.norm(tp[t+W]-tp[t]) < 0.005 and np.linalg.norm(rp[t]-tp[t]) < 1.0:
                st[t:t+W] = True
        out[r["success"]].append((st.sum(), n))
    allst = sum(a for v in out.values() for a, _ in v); alln = sum(n for v in out.values() for _, n in v)
    print(d.split('/')[-1], "stalled steps %d of %d (%.1f %%)" % (allst, alln, 100 * allst / alln),
          "failures with >= 100 stalled steps: %d of %d" % (sum(a >= 100 for a, _ in out[False]), len(out[False])))
