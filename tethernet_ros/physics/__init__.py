"""The solver's physics. On import, cached kernels compiled from other sources are dropped
(jit_cache: numba would otherwise reuse a called kernel's old code)."""
from tethernet_ros.physics.jit_cache import drop_stale_kernels

drop_stale_kernels()
