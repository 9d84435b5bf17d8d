"""Wire protocol constants: LCM channels and the default URL (DESIGN.md, "Processes and wire
protocol"). Message layouts live in ``lcm_types/*.lcm``."""

DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"

LOWCMD = "G1_LOWCMD"
LOWSTATE = "G1_LOWSTATE"
SIM_TRUTH = "G1_SIM_TRUTH"
PROMPT = "RGD_PROMPT"
PROMPT_EVENT = "RGD_PROMPT_EVENT"
CONTROL = "RGD_CONTROL"
STATUS = "RGD_STATUS"

CHANNELS = (LOWCMD, LOWSTATE, SIM_TRUTH, PROMPT, PROMPT_EVENT, CONTROL, STATUS)


class LcmUrlError(ValueError):
    """LCM could not open a URL (bad address, port or provider): bad input, not a crash."""


def open_lcm(url: str):
    """An ``lcm.LCM`` on ``url``; a URL LCM refuses raises ``LcmUrlError`` naming it, which
    every command turns into one line and exit 2. (lcm is imported here, not at module top,
    so the constants above stay importable without it.)"""
    import lcm

    try:
        return lcm.LCM(url)
    except RuntimeError as e:  # lcm's only word for it: "Couldn't create LCM"
        raise LcmUrlError(f"cannot open LCM URL {url!r}: {e}") from None
