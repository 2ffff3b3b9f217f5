# issue 59, call 3 (carry .dev59/whl, p1; a fresh machine): the wheels into /tmp/site, Warp's part 1 kept in /tmp/wp
set -x
[ -f .dev59/whl/trimesh-5.2.5-py3-none-any.whl ] || exit 9
. .dev59/common.sh
mkdir -p /tmp/wp && cp .dev59/p1/part1 /tmp/wp/part1
nvidia-smi -L; nproc; git log -1 --format=%h 2>/dev/null
python3 -c "import jax, jaxlib, mujoco; from mujoco import mjx; print(jax.devices(), jax.__version__, jaxlib.__version__, mujoco.__version__)"
ls -la /tmp/wp
