"""The controller daemon (``rgd serve``): the process that would run on the G1's Jetson.

It imports no training code: only ``policies`` (networks and artifact loading), ``sim`` facts
and the LCM types.
"""
