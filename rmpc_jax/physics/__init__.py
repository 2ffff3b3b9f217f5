"""The look-ahead's physics: K imagined futures of H control steps, and the engines that step them.

* :mod:`~rmpc_jax.physics.rollout`: one sample's future (``rollout_one``), batched in one
  place (``lookahead``), and the paper's reward.
* :mod:`~rmpc_jax.physics.mjx`: MJX's control step (``physics_step``), the default engine.
* :mod:`~rmpc_jax.physics.c`: C MuJoCo on a thread pool (``CPhysics``), through the host-call
  primitive of :mod:`~rmpc_jax.physics.c_step`.
* :mod:`~rmpc_jax.physics.warp`: MuJoCo Warp, its data resident on the GPU (``WarpPhysics``).
* :mod:`~rmpc_jax.physics.backend`: the engine for a backend name (``physics_backend``), and
  the fastest one installed (``fastest_backend``).

Nothing is imported here, so that ``import rmpc_jax.physics.rollout`` loads no C engine.
"""
