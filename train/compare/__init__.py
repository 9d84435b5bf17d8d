"""The paper's comparisons, reproduced on this machine (issue 8).

``rgd eval pipeline`` (``train.compare.pipeline``): the latent (retargeting-free, "implicit")
pipeline vs the explicit one (decode -> retarget -> track), time cost per stage and tracking,
in-process and through the LCM stack; a table shaped like the paper's Table 3 plus JSON.

``rgd eval ablations`` (``train.compare.ablations``): diffusion vs MLP student, seen vs
held-out families (with which parts saw them, from the manifest), DDIM steps vs tick latency
vs success (a PNG curve), teacher with vs without causal adaptive sampling, number of
experts, and the generator's diffusion head, MLP vs DiT (``train.compare.head``).

``config`` holds both configs and their presets, ``common`` the quick-mode artifacts and data
and the Markdown helpers.
"""
