"""The goal-reaching ant walker that collects antmaze data: the policy and task (policy), its
SAC (sac) and its training (training, which needs the `[ant]` extra: stable-baselines3)."""
