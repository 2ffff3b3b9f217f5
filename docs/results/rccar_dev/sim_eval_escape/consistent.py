"""Each escape episode equals the base episode up to the first step the escape counter reaches N."""
import json,gzip,sys,numpy as np
def rows(p):
    f=gzip.open(p,'rt') if p.endswith('gz') else open(p)
    return {r['scene']:r for r in map(json.loads,f)}
a=rows(sys.argv[1]); b=rows(sys.argv[2]); N=int(sys.argv[3]) if len(sys.argv)>3 else 50
def trig(r,N=N,R=0.6):
    T=np.array(r['target_path']);P=np.array(r['robot_path']);anchor=np.full(2,np.inf);c=0
    for t in range(len(T)-1):
        if not np.linalg.norm(T[t]-anchor)<=0.01: anchor=T[t]; c=0
        else: c = c+1 if np.linalg.norm(P[t]-T[t])<R else 0
        if c>=N: return t
    return None
ok=0; never=0
for s in a:
    ta=trig(a[s]); pa=np.array(a[s]['robot_path']); pb=np.array(b[s]['robot_path'])
    n=min(len(pa),len(pb)); d=np.flatnonzero(np.abs(pa[:n]-pb[:n]).max(1)>0); div=d[0] if len(d) else None
    good=(div is None) if ta is None else (div is None or div>=ta)
    ok+=good; never+= ta is None
    if not good: print('scene',s,'trigger',ta,'diverge',div)
print(f'{ok} of {len(a)} consistent; {never} never trigger (these must be identical)')
