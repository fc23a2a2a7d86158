"""swarmpc navigation, version 0 (PettingZoo). A thin entry module, MPE2-style::

    from swarmpc import navigation_v0
    env = navigation_v0.parallel_env(config="configs/scenarios/rigid3d_swap4.json", max_cycles=200)
    observations, infos = env.reset(seed=0)

Keyword arguments are the fields of :class:`swarmpc.navigation.NavigationConfig`.
"""

from .navigation import NavigationConfig, NavigationParallelEnv, env, parallel_env, raw_env

__all__ = ["NavigationConfig", "NavigationParallelEnv", "env", "parallel_env", "raw_env"]
