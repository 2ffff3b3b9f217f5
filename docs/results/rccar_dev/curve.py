import sys, numpy as np
z = np.load(sys.argv[1]); n = len({k.split('_')[-1] for k in z.files})
Ts = [int(t) for t in (sys.argv[2] if len(sys.argv) > 2 else "80,100,120,150,200,250,300").split(",")]
print(f"{'T':>4} {'succ':>6} {'final':>6} {'coll':>6}")
for T in Ts:
    s = f = c = 0.0
    for i in range(n):
        st = int(z[f"steps_{i}"]); ok = bool(z[f"success_{i}"])
        end = min(T, st)
        s += ok and st <= T
        f += z[f"dist_{i}"][end]
        mv = z[f"moved_{i}"][:end]; c += mv.sum() / max(end, 1)
    print(f"{T:4d} {int(s):3d}/{n} {f/n:6.3f} {c/n*100:5.2f}%")
