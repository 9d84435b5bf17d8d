"""Tracking environments for the teacher and the student (on ``sim.batch.G1SimBatch``).

``TrackingEnv`` (``tracking_env``) with its ``TrackingEnvConfig`` (``config``); the reference
motions (``motion_lib``), causal adaptive sampling (``cas``), the termination curriculum
(``curriculum``), the reward table (``rewards``) and the observations (``observations``).
"""
