"""rmpc_jax: Riemannian Motion Predictive Control for nonprehensile pushing in JAX + MJX.

Data flows through the modules in this order:

* ``library``  – the YCB-like object library (dimensions, masses, meshes).
* ``scene``    – the JSON scene schema, validation, MJCF and MJX compilation (host side).
* ``robots``   – robot kinds, one module each: turning an RMP acceleration into controls.
* ``rmp``      – the RMPflow acceleration field with sampled node weights.
* ``physics``  – the batched look-ahead, the paper's reward, and its engines (MJX, C, Warp).
* ``planners`` – RMPC and its baselines as ``(init, step)`` pairs.
* ``loop``     – closed-loop episodes in the MJX or a host world, and their statistics.
* ``perception`` – depth point clouds to a scene (Real-to-Sim), for the perturbed world.
* ``study``    – running and storing studies (``experiments.sim_eval``).
* ``analysis``, ``bench`` – comparing finished studies; timing and profiling.
"""

__version__ = "0.1.0"
