"""Training the language side: motion autoencoder, text->latent generator, text-motion evaluator.

* ``config``: typed training configs with presets (kinds ``train.autoencoder``,
  ``train.generator``, ``train.evaluator``, ``eval.generation``), distinct from ``net.*``.
* ``data``: dataset folders (HumanML3D or MotionMillion layout), validated up front, and the
  deterministic, rank-sharded batch sampler every trainer uses.
* ``loop``: the shared training loop (AdamW, warm-up, EMA, checkpoints, resume, SIGTERM, NaN,
  TensorBoard, throughput); ``dist``: torchrun / DDP.
* ``autoencoder``, ``generator``, ``evaluator``: the three trainers (``run_train_*``).
* ``evaluator_net``: the text and motion encoders; ``text``: cached MiniLM features;
  ``models``: the ``model.pt`` each run leaves, batched encode/decode.
* ``metrics`` (Guo et al.'s metrics on embeddings), ``sampling`` (batched generation),
  ``eval_context``, ``generation_eval``, ``families``, ``generalization``, ``report``:
  ``rgd eval generation``; ``render``: the MP4 gallery.
* ``export`` and ``pipeline``: the artifact, and ``rgd train all-language``.
"""
