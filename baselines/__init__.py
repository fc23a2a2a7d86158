"""Baseline policies for swarmpc: learned (PPO, SAC with Stable-Baselines3; the `rl` extra)
and classical ones, all implementing the policy protocol of `swarmpc.policies`."""
