"""The teachers whose actions label DAgger's states: ``--teacher`` alone, or with
``family_teachers`` one teacher per group of motion families, each labelling the states of
its families' clips: one student distilled from specialists, e.g. a teacher fine-tuned on
the gait clips alone (it marches, and loses the other families) for the gait families and
the general teacher (it keeps them, and does not march) for the rest.

Every teacher reads the observation the student's environment (the main teacher's) makes
and its action means joint targets there, so the fields that define both must agree."""

from __future__ import annotations

import numpy as np
import torch

from policies.manifest import sha256_file
from policies.teacher import TeacherActorCritic
from train.envs.clip_sampling import require_clips_of
from train.teacher import checkpoint as ck

# the environment fields that fix a teacher's observation and what its action means
LABEL_FIELDS = ("residual", "action_scale", "action_clip", "proprio_history")


class TeacherMismatch(ValueError):
    """A family teacher that cannot label in the main teacher's environment."""


def check_label_compatible(main_env: dict, env: dict | None, where: str) -> None:
    """``TeacherMismatch`` naming the first field in which ``env`` differs from ``main_env``."""
    if env is None:
        raise TeacherMismatch(f"{where}: the teacher file records no environment")
    for k in LABEL_FIELDS:
        if main_env.get(k) != env.get(k):
            raise TeacherMismatch(
                f"{where}: env.{k} is {env.get(k)!r}, the main teacher's is "
                f"{main_env.get(k)!r}; its actions would mean other joint targets"
            )


class LabelTeachers:
    """``nets[which[clip]]`` labels the states of clip ``clip``."""

    def __init__(self, nets: list[TeacherActorCritic], which: np.ndarray):
        dims = {n.cfg.obs_dim for n in nets}
        if len(dims) != 1:
            raise TeacherMismatch(f"teachers read {sorted(dims)} observation values, not one")
        self.nets, self.which = nets, np.asarray(which, np.int64)

    @classmethod
    def load(
        cls,
        main: TeacherActorCritic,
        main_env: dict,
        family_teachers: dict[str, str],
        families: list[str],
        where: str,
    ) -> LabelTeachers:
        """``main`` for every clip but those of ``family_teachers``' families, which their
        teacher files label (each loaded once). ``families``: each clip's family; every
        family named must be among them."""
        require_clips_of(family_teachers, families, where, " to label (family_teachers)")
        paths = sorted(set(family_teachers.values()))
        nets = [main]
        for p in paths:
            net, env = ck.load_teacher(p)
            check_label_compatible(main_env, env, str(p))
            nets.append(net)
        index = {p: k + 1 for k, p in enumerate(paths)}
        which = [index[family_teachers[f]] if f in family_teachers else 0 for f in families]
        return cls(nets, np.array(which, np.int64))

    @property
    def num_teachers(self) -> int:
        return len(self.nets)

    @torch.no_grad()
    def action_mean(self, obs: np.ndarray, clip: np.ndarray) -> np.ndarray:
        """(N, A) each env's action by the teacher of its clip."""
        x = torch.as_tensor(obs)
        if self.num_teachers == 1:
            return self.nets[0].action_mean(x).double().numpy()
        who = self.which[clip]
        out = np.empty((len(obs), self.nets[0].cfg.action_dim))
        for k, net in enumerate(self.nets):
            ids = np.flatnonzero(who == k)
            if len(ids):
                out[ids] = net.action_mean(x[ids]).double().numpy()
        return out


def teacher_files_sha256(main: str, family_teachers: dict[str, str]) -> dict[str, str]:
    """Each labelling teacher's sha256, by the path given (a run folder's by the file it
    resolves to, as ``load_teacher`` does): what a resumed run must still read."""
    paths = sorted({main, *family_teachers.values()})
    return {p: sha256_file(ck.teacher_file(p)) for p in paths}


def check_teachers_unchanged(recorded: dict[str, str], now: dict[str, str], run: str) -> None:
    """``TeacherMismatch`` naming the first teacher file that is not the one ``run`` began
    with: DAgger's later labels would come from another policy than its earlier ones."""
    for p in sorted(set(recorded) | set(now)):
        was, is_ = recorded.get(p), now.get(p)
        if was == is_:
            continue
        if was is None:
            why = f"was not a teacher of {run} when it began"
        elif is_ is None:
            why = f"labelled {run} until now (sha256 {was}) and is no longer one of its teachers"
        else:
            why = f"changed since {run} began (sha256 {was} then, {is_} now)"
        raise TeacherMismatch(f"{p}: {why}; resume with the same teacher files, or train a new run")


def families_unseen_by_labellers(main: str, family_teachers: dict[str, str]) -> list[str]:
    """The families whose labelling teacher was trained without them: the main teacher's
    held-out families it still labels, and each family teacher's own among its families."""
    own = {p: set(ck.teacher_excluded_families(p)) for p in {main, *family_teachers.values()}}
    unseen = {f for f in own[main] if f not in family_teachers}
    unseen |= {f for f, p in family_teachers.items() if f in own[p]}
    return sorted(unseen)
