"""Everything that learns: pure PyTorch networks, samplers and the artifact path.

``observation`` (the layout), ``config`` (sizes and presets), ``autoencoder``, ``generator``
(+ ``diffusion_head``, ``masking``, ``diffusion``), ``text_encoder``, ``teacher``, ``student``
(+ ``student_fast``, the run-time form), ``export`` (write artifacts) and ``artifact`` /
``manifest`` (load and check them; what the daemon imports). Nothing here imports ``train``.
"""
