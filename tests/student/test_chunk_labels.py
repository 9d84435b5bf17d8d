"""Action chunks in DAgger: each state's label is the teacher's action there and at the next
states its env visits, never across a reset."""

from __future__ import annotations

import numpy as np

from train.student.dagger import ChunkLabels


def test_chunks_follow_each_env_and_repeat_the_last_label_after_its_episode_ends():
    labels = [np.full((2, 23), float(t)) for t in range(5)]  # step t labels every env with t
    hist = [np.full((2, 750), float(t)) for t in range(5)]
    cl, out = ChunkLabels(3), []
    for t in range(5):
        done = cl.step(hist[t], hist[t][:, :64], labels[t])
        out.append(done)
        if t == 1:
            cl.episodes_ended(np.array([1]))  # env 1 is reset after step 1
    assert out[0] is None and out[1] is None
    firsts = [o[2][:, ::23] for o in out[2:]]  # the chunk's actions, one value each
    np.testing.assert_array_equal(firsts[0], [[0, 1, 2], [0, 1, 1]])  # step 0's chunk
    np.testing.assert_array_equal(firsts[1], [[1, 2, 3], [1, 1, 1]])
    np.testing.assert_array_equal(firsts[2], [[2, 3, 4], [2, 3, 4]])  # env 1's new episode
    assert [o[0][0, 0] for o in out[2:]] == [0.0, 1.0, 2.0]  # each with its own state


def test_a_horizon_of_one_adds_each_sample_at_its_own_step():
    cl = ChunkLabels(1)
    h, lab = np.zeros((3, 750)), np.arange(69.0).reshape(3, 23)
    got = cl.step(h, h[:, :64], lab)
    assert got is not None and np.array_equal(got[2], lab) and not cl.pending
