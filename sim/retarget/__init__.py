"""Human (HumanML3D 22 joints) -> Unitree G1 retargeting, at run time and for the data.

``retarget(joints, fps=20, setting="fast"|"phc", cfg) -> G1Motion`` (``sim.retarget.api``):
key-point IK with mink (``fast``) or the PHC-style whole-clip optimisation (``phc``), with
skeleton scaling, joint limits, contacts, ground clearance and smoothing. The daemon's explicit
pipeline (``rgd serve --pipeline explicit``) and the data build (``train.retarget.batch``) call
the same function; the data-side stability filter stays in ``train.retarget``.
"""
