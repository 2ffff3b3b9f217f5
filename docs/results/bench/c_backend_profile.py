import time, jax, numpy as np, sys
from rmpc_jax.scene import compile_scene, random_scene
from rmpc_jax.study.bench import lookahead_fn, DEFAULT_SEED
from rmpc_jax import rmp
from rmpc_jax import c_lookahead as cl
K,H,S=int(sys.argv[1]),int(sys.argv[2]),5
c=compile_scene(random_scene(DEFAULT_SEED,6))
acc={"host":0.0,"n":0,"step":0.0}
orig=cl.CPhysics._host
def host(self,*a):
    t=time.perf_counter(); r=orig(self,*a); acc["host"]+=time.perf_counter()-t; acc["n"]+=1; return r
cl.CPhysics._host=host
import mujoco.batch as mb
ostep=mb.Batch.step
def st(self,*a,**k):
    t=time.perf_counter(); r=ostep(self,*a,**k); acc["step"]+=time.perf_counter()-t; return r
mb.Batch.step=st
run,_=lookahead_fn(c,K,H,S,backend="c")
keys=jax.random.split(jax.random.PRNGKey(1),8)
jax.block_until_ready(run(rmp.sample_weights(keys[0],K)))
for k in acc: acc[k]=0
t=time.perf_counter()
for i in range(1,6): jax.block_until_ready(run(rmp.sample_weights(keys[i],K)))
tot=(time.perf_counter()-t)/5
print(f"total {tot*1e3:.1f} ms  host {acc['host']/5*1e3:.1f} ms  batch.step {acc['step']/5*1e3:.1f} ms  calls/la {acc['n']/5}")
# no-op physics: the JAX side + callback cost alone
def noop(self, layout, substeps, sizes, flat, state):
    state=np.asarray(state); return np.ascontiguousarray(state[..., :sum(sizes[:4])])
cl.CPhysics._host=noop
run2,_=lookahead_fn(c,K,H,S,backend="c")
jax.block_until_ready(run2(rmp.sample_weights(keys[0],K)))
t=time.perf_counter()
for i in range(1,6): jax.block_until_ready(run2(rmp.sample_weights(keys[i],K)))
print(f"noop-physics total {(time.perf_counter()-t)/5*1e3:.1f} ms")
