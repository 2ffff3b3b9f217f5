# sourced by every call (issue 59): wheels into /tmp/site, the repo on the path, logs unbuffered
export PYTHONUNBUFFERED=1 NCCL_NVLS_ENABLE=0
export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache
if [ ! -d /tmp/site/mujoco ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target /tmp/site .dev59/whl/*.whl || exit 1
fi
export PYTHONPATH=/tmp/site:$PWD
