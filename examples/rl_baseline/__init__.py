"""The RL baseline comparison (``python examples/rl_baseline``): PPO vs the
active-inference agent vs a random policy on the same fixed (start, goal)
pairs. Modules: ``pairs`` (the fixed pairs), ``sb3_vec_env`` (SB3 VecEnv over
the native vector env), ``policies``, ``evaluation``, ``ppo_training``,
``model_bank`` (the agent's models and their cost), ``report``,
``vec_env_bench`` (``--bench-vec-env``), ``cli``."""
