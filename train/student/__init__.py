"""``rgd train student``: DAgger from the teacher on the tracking environment.

``config`` (presets ``train.student``: quick, default, paper), ``latents`` (each clip's latent
tokens, made as deployment makes them and indexed by the daemon's ``token_slot``),
``dagger`` (mixture rollout, teacher labels, aggregated buffer, the regression step),
``runner`` (``run_train_student``: checkpoints, resume, NaN stop) and ``export`` (the
artifact, with the observation-layout check).
"""
