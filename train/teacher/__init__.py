"""``rgd train teacher``: PPO with the MoE actor on the tracking environment.

``config`` (presets ``train.teacher``: quick, default, paper), ``ppo`` (rollout storage, GAE,
the clipped update with gradient all-reduce), ``dist`` (torchrun/gloo), ``evaluate``
(tracking metrics and the error-based filter), ``checkpoint`` and ``runner``
(``run_train_teacher``).
"""
