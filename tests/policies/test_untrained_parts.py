"""An artifact says which of its networks are placeholders, so the daemon can warn."""

from __future__ import annotations

from pathlib import Path

from policies.manifest import read_manifest, untrained_parts


def test_random_artifact_is_all_placeholder(random_artifacts):
    m = read_manifest(Path(random_artifacts))
    assert untrained_parts(m) == ["student", "generator", "autoencoder"]


def test_placeholder_student_and_trained_generator(random_artifacts):
    m = read_manifest(Path(random_artifacts))
    lang = m.model_copy(update={"training_config": {"student": "untrained placeholder (x)",
                                                    "generator": {"steps": 5000}}})  # fmt: skip
    assert untrained_parts(lang) == ["student"]
    trained = m.model_copy(update={"training_config": {"teacher": "runs/t", "steps": 10}})
    assert untrained_parts(trained) == []
