"""``rgd eval tracking``: success, E_mpjpe and E_mpkpe of a student artifact on held-out clips.

``config`` (presets ``eval.tracking``), ``inprocess`` (the artifact's student on the batched
environment), ``lcm_stack`` (``rgd sim`` + ``rgd serve`` over LCM, driven by captions),
``report`` (alignment, aggregation per family, table, JSON, videos) and ``runner``
(``run_eval_tracking``).
"""
