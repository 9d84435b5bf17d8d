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
