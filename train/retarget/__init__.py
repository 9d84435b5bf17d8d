"""The data side of retargeting: the stability filter (``train.retarget.stability``), batch
processing of a HumanML3D folder (``train.retarget.batch``), metrics and videos.

The retargeter itself (``retarget(joints, fps, setting, cfg) -> G1Motion``) is run-time code
and lives in ``sim.retarget`` (the daemon's explicit pipeline uses it too).
"""
