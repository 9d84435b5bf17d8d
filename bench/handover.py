"""Falls at the end of a motion: how often the robot goes down after a prompt, by what holds
it between motions, on the real G1 model on the floor (no gantry).

    python bench/handover.py [--artifacts artifacts/default] [--seeds 4] [--durations 2 4]
                             [--idle-s 6] [--settings stand+settle ...] [--json out.json]

The daemon's control core (``Controller``) runs in-process against ``G1Sim`` with the sim's
18-30 ms command latency, as ``rgd serve --sim`` does without LCM: stand up, IDLE, then a
prompt's latents from the artifact's own generator, then ``--idle-s`` of IDLE. Each prompt
x duration x seed is run under each hand-over setting:

* ``stand``: IDLE ramps to home at the stand gains the moment the last token is used;
* ``stand+settle`` (the default): first a settle phase, the student on the idle prompt's
  latent ("stand still") until the robot is still (``settle_*`` of ``ServeConfig``), then
  the ramp;
* ``stand+settle_last``: the same, but the settle phase holds the motion's last token;
* ``policy``: the student on the idle latent holds the robot through IDLE;
* ``policy+settle``: the same after a settle phase on the last token.

A run falls when the daemon goes to damping (tilt or height fault) or the pelvis drops under
0.45 m; the table says when (during the motion, or after it).
"""

from __future__ import annotations

import argparse
import json

import torch

from policies.artifact import load_artifact
from policies.observation import CONTROL_HZ
from rgd.daemon.config import ServeConfig
from rgd.daemon.controller import Controller, ControlSpec, Mode
from rgd.daemon.pipeline import PromptPipeline
from rgd.daemon.prompts import Prompt
from sim.config import G1SimConfig
from sim.g1sim import G1Sim

PROMPTS = (
    "wave your right hand",
    "raise both arms",
    "bow",
    "squat down",
    "kick with the right leg",
    "jump in place",
    "walk forward",
    "turn around in place",
)
SETTINGS = {
    "stand": dict(idle_control="stand", settle_max_s=0.0),
    "stand+settle": dict(idle_control="stand"),
    "stand+settle_last": dict(idle_control="stand", settle_latent="last"),
    "policy": dict(idle_control="policy", settle_max_s=0.0),
    "policy+settle": dict(idle_control="policy", settle_latent="last"),
}
FALL_M = 0.45


class _Quiet:
    def transition(self, old, new, reason):
        pass

    def prompt(self, kind, motion, reason, now):
        pass


def _tick(ctrl: Controller, sim: G1Sim) -> None:
    ctrl.tick(sim.time)
    sim.run(1.0 / CONTROL_HZ)


def one_run(art, pipe, idle, prompt: str, duration: float, seed: int, idle_s: float, cfg):
    """``None`` if the robot stayed up, else ``"motion"`` or ``"after"`` (when it fell)."""
    sim = G1Sim(G1SimConfig(latency_ms=(18.0, 30.0), seed=seed))
    ctrl = Controller(art.student, ControlSpec.from_manifest(art.manifest), cfg, sim, _Quiet())
    ctrl.on_tokens(None, idle, True, sim.time)
    while ctrl.mode != Mode.IDLE and sim.time < 10.0:
        _tick(ctrl, sim)
    tokens, _ = pipe.run(prompt, duration, seed)
    ctrl.on_tokens(Prompt("p", prompt, duration, 0, sim.time), tokens, True, sim.time)
    t_end = sim.time + duration
    while sim.time < t_end + idle_s:
        _tick(ctrl, sim)
        if ctrl.mode == Mode.DAMP or sim.data.qpos[2] < FALL_M:
            return "motion" if sim.time <= t_end else "after"
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--artifacts", default="artifacts/default")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--durations", type=float, nargs="+", default=[2.0, 4.0])
    ap.add_argument("--idle-s", type=float, default=6.0, help="IDLE after the motion [s].")
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--settings", nargs="+", choices=list(SETTINGS), default=list(SETTINGS),
        help="Hand-over settings to run (default: all).",
    )  # fmt: skip
    a = ap.parse_args()
    settings = {k: SETTINGS[k] for k in a.settings}
    torch.set_num_threads(1)
    art = load_artifact(a.artifacts)
    pipe = PromptPipeline(art, "latent", "fast")
    base = ServeConfig()
    idle = pipe.run(base.idle_prompt, base.idle_duration_s, 0)[0]
    runs = len(PROMPTS) * len(a.durations) * a.seeds
    out = {"artifacts": a.artifacts, "runs_per_setting": runs, "idle_s": a.idle_s}
    print(f"{a.artifacts}: {runs} runs per setting ({len(PROMPTS)} prompts x "
          f"{a.durations} s x {a.seeds} seeds), {a.idle_s} s of IDLE after each")  # fmt: skip
    print(f"{'setting':<18} {'falls':>6} {'in motion':>10} {'after':>6}")
    for name, over in settings.items():
        cfg = base.model_copy(update=over)
        when = [
            one_run(art, pipe, idle, p, d, s, a.idle_s, cfg)
            for p in PROMPTS
            for d in a.durations
            for s in range(a.seeds)
        ]
        n_motion, n_after = when.count("motion"), when.count("after")
        per = len(when) // len(PROMPTS)
        by_prompt = {
            p: {k: when[i * per : (i + 1) * per].count(k) for k in ("motion", "after")}
            for i, p in enumerate(PROMPTS)
        }
        out[name] = {
            "falls": (n_motion + n_after) / runs,
            "in_motion": n_motion,
            "after": n_after,
            "by_prompt": by_prompt,
        }
        print(f"{name:<18} {(n_motion + n_after) / runs:>6.2f} {n_motion:>10d} {n_after:>6d}",
              flush=True)  # fmt: skip
    print(f"falls per prompt ({len(a.durations) * a.seeds} runs each), in motion / after:")
    for p in PROMPTS:
        cells = "  ".join(
            f"{n}: {out[n]['by_prompt'][p]['motion']}/{out[n]['by_prompt'][p]['after']}"
            for n in settings
        )
        print(f"  {p:<26} {cells}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
