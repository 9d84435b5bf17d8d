"""``rgd data``: batch retargeting of a HumanML3D folder, bad input, resume, card, CLI."""

from __future__ import annotations

import json
import subprocess

import imageio.v3 as iio
import numpy as np
import pytest

from sim.g1_motion import G1Motion
from sim.human_features import joints_to_features
from tests.conftest import rgd_exe
from tests.retarget import motions as mo
from train.data.build import (
    DataBuildConfig,
    DataImportConfig,
    content_hash,
    run_data_build,
    run_data_import,
    run_data_process,
)
from train.data.humanml3d import write_clip, write_split
from train.retarget.batch import process_folder, status_path
from train.retarget.config import ProcessConfig

GOOD = {
    "walk": (mo.walk, ["a person walks forward", "someone takes a few steps"]),
    "stand": (mo.stand, ["a person stands still"]),
    "arm": (mo.raise_left_arm, ["a person raises the left arm"]),
}
BAD = {"nan_clip": "NaN", "wide_clip": "wrong feature size 200", "short_clip": "fewer than",
       "junk_clip": "unknown format"}  # fmt: skip


def make_folder(root) -> list[str]:
    """A HumanML3D folder with good clips, an unstable one and four broken ones."""
    for name, (fn, caps) in GOOD.items():
        write_clip(root, name, joints_to_features(fn()), caps, meta={"family": name})
    write_clip(root, "lean", joints_to_features(mo.lean()), ["a person leans far forward"])
    feats = joints_to_features(mo.stand())
    bad = feats.copy()
    bad[5, 7] = np.nan
    np.save(root / "new_joint_vecs" / "nan_clip.npy", bad)
    np.save(root / "new_joint_vecs" / "wide_clip.npy", np.zeros((60, 200), np.float32))
    np.save(root / "new_joint_vecs" / "short_clip.npy", feats[:10])
    (root / "new_joint_vecs" / "junk_clip.npy").write_bytes(b"this is not a numpy file")
    names = [*GOOD, "lean", *BAD]
    write_split(root, "train", names)
    return names


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    base = tmp_path_factory.mktemp("hml")
    hml, out = base / "humanml3d", base / "out"
    make_folder(hml)
    cfg = ProcessConfig(workers=1)
    card = run_data_process(hml, out, cfg, {"kind": "humanml3d", "path": str(hml)})
    return hml, out, cfg, card


def status(out, name) -> dict:
    return json.loads(status_path(out, name).read_text())


def test_good_clips_kept_bad_rejected_with_file_and_reason(built):
    hml, out, _, card = built
    for name in GOOD:
        st = status(out, name)
        assert st["kept"], st
        m = G1Motion.load(out / "g1" / f"{name}.npz")
        assert m.captions == GOOD[name][1] and m.meta["source"]["clip"] == name
        assert m.meta["family"] == name and m.meta["shown"] == [name]  # what exclusion reads
    for name, why in BAD.items():
        st = status(out, name)
        assert not st["kept"] and st["stage"] == "input"
        assert why in st["reason"] and f"{name}.npy" in st["reason"]
        assert not (out / "g1" / f"{name}.npz").exists()
    lean = status(out, "lean")
    assert not lean["kept"] and lean["stage"] == "stability"
    assert lean["reason"].startswith("unstable_run")
    n = card["counts"]
    assert (n["clips"], n["kept"], n["rejected_input"], n["dropped_unstable"]) == (8, 3, 4, 1)
    assert (out / "g1" / "train.txt").read_text().split() == list(GOOD)  # source order


def test_card_and_config(built):
    _, out, _, card = built
    on_disk = json.loads((out / "card.json").read_text())
    assert on_disk["counts"] == card["counts"]
    assert on_disk["families"]["walk"]["kept"] == 1
    assert on_disk["text"]["captions"] == 4 and on_disk["text"]["vocabulary"] > 5
    assert on_disk["durations_s"]["n"] == 3
    assert on_disk["retarget_quality"]["foot_sliding_cm_per_contact_frame"]["max"] < 0.5
    md = (out / "CARD.md").read_text()
    assert "3 kept" in md and "nan_clip" in md and "unstable_run" in md
    assert len(card["content_sha256"]) == 64


def test_resume_skips_finished_clips(built):
    hml, out, cfg, card = built
    stamp = (out / "g1" / "walk.npz").stat().st_mtime_ns
    again = process_folder(hml, out, cfg)
    assert again["processed"] == 0 and again["resumed_skipped"] == 8
    # an interrupted clip: its motion was written but not its status -> redone, alone
    status_path(out, "stand").unlink()
    (out / "g1" / ".arm.npz.123.tmp").write_bytes(b"half")  # a leftover temp file
    again = process_folder(hml, out, cfg)
    assert again["processed"] == 1 and status(out, "stand")["kept"]
    assert (out / "g1" / "walk.npz").stat().st_mtime_ns == stamp
    assert content_hash(out, hml) == card["content_sha256"]  # same content, same hash


def test_cli_import_humanml3d_and_show(built, tmp_path):
    hml, _, _, _ = built
    out = tmp_path / "imp"
    r = subprocess.run(
        [*rgd_exe(), "data", "import", "humanml3d", str(hml), "--out", str(out),
         "--workers", "1", "--max-clips", "3", "--balance", "lipm", "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "kept" in r.stdout and (out / "CARD.md").is_file() and (out / "config.json").is_file()
    saved = json.loads((out / "config.json").read_text())
    assert saved["process"]["retarget"]["balance"] == "lipm"  # the resolved config says so
    video = tmp_path / "arm.mp4"
    r = subprocess.run(
        [*rgd_exe(), "data", "show", "arm", "--data", str(out), "--out", str(video),
         "--width", "320", "--height", "192", "--fps", "10"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    frames = list(iio.imiter(video))
    motion = G1Motion.load(out / "g1" / "arm.npz")
    assert len(frames) == int(motion.duration_s * 10)
    assert frames[0].shape == (192, 320, 3) and frames[len(frames) // 2].std() > 10


def test_cli_rejects_bad_arguments(tmp_path):
    missing, o = str(tmp_path / "nope"), str(tmp_path / "o")
    r = subprocess.run([*rgd_exe(), "data", "import", "humanml3d", missing, "--out", o,
                        "--quiet"], capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 2 and "no such file" in r.stderr
    r = subprocess.run([*rgd_exe(), "data", "show", "nothing", "--out", str(tmp_path / "x.mp4")],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 2 and "nothing" in r.stderr
    r = subprocess.run([*rgd_exe(), "data", "build", "--preset", "huge"], capture_output=True,
                       text=True)  # fmt: skip
    assert r.returncode == 2 and "huge" in r.stderr


def test_small_synth_build_two_workers(tmp_path):
    cfg = DataBuildConfig(
        out=str(tmp_path / "d"), synth_preset="quick", families=("walk_forward", "squat"),
        clips_per_family=1, process=ProcessConfig(workers=2),
    )  # fmt: skip
    seen: dict[str, int] = {}
    card = run_data_build(cfg, progress=lambda stage, done, total: seen.update({stage: total}))
    out = tmp_path / "d"
    assert set(seen) == {"rgd-synth", "retarget"}
    assert card["counts"]["clips"] == 4 and card["counts"]["kept"] >= 3  # clips + mirrored
    assert set(card["families"]) >= {"walk_forward", "squat"}
    assert (out / "humanml3d" / "all.txt").is_file() and (out / "humanml3d" / "texts").is_dir()
    assert DataBuildConfig.load(out / "config.json") == cfg
    assert len(list((out / "g1").glob("*.npz"))) == card["counts"]["kept"]


@pytest.mark.slow
def test_cli_build_quick_preset(tmp_path):
    out = tmp_path / "d"
    r = subprocess.run([*rgd_exe(), "data", "build", "--preset", "quick", "--out", str(out),
                        "--quiet"], capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    card = json.loads((out / "card.json").read_text())
    assert card["counts"]["kept"] > 0.9 * card["counts"]["clips"]
    assert len(card["families"]) >= 30
    assert (out / "humanml3d" / "train.txt").is_file() and (out / "CARD.md").is_file()


def test_import_motionmillion_converts_retargets_and_reports(tmp_path):
    from train.data.motionmillion import (
        joints_to_mm272,
        resample_joints,
        write_mm_clip,
        write_mm_split,
    )

    mm = tmp_path / "mm"
    walk30 = resample_joints(mo.walk(), 20.0, 30.0)  # MotionMillion is at 30 fps
    write_mm_clip(mm, "walk", joints_to_mm272(walk30), ["a person walks forward"])
    write_mm_clip(mm, "flat", np.zeros((90, 100), np.float32), ["wrong layout"])
    write_mm_split(mm, "all", ["walk", "flat"])
    out = tmp_path / "out"
    card = run_data_import(
        DataImportConfig(kind="motionmillion", source=str(mm), out=str(out),
                         process=ProcessConfig(workers=1))
    )  # fmt: skip
    assert card["counts"]["kept"] == 1 and card["counts"]["rejected_convert"] == 1
    assert "flat" in card["not_kept"] and "272" in card["not_kept"]["flat"]
    m = G1Motion.load(out / "g1" / "walk.npz")
    assert m.root_pos[-1, 0] - m.root_pos[0, 0] > 1.0 and m.captions == ["a person walks forward"]


def test_cli_import_bvh_real_cmu_clips(shared_dir, tmp_path):
    """The real CMU walk imports, kept, and with --balance its pelvis is moved over the
    stance foot while its feet stay where the capture put them. Its final wide stance (feet
    0.75 m apart, one foot's contact missed) would move the pelvis 0.40 m: cut to 0.25 m."""
    out = tmp_path / "bvh"
    r = subprocess.run(
        [*rgd_exe(), "data", "import", "bvh", str(shared_dir / "data" / "cmu_bvh"),
         "--out", str(out), "--workers", "1", "--balance", "lipm", "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    card = json.loads((out / "card.json").read_text())
    assert card["counts"]["clips"] == 2 and card["counts"]["retarget_failed"] == 0
    walk = status(out, "131_01_start_walk_stop")
    assert walk["kept"], walk
    m = G1Motion.load(out / "g1" / "131_01_start_walk_stop.npz")
    assert np.linalg.norm(m.root_pos[-1, :2] - m.root_pos[0, :2]) > 1.0  # it walks
    assert m.foot_contact[:, 0].any() and m.foot_contact[:, 1].any()
    assert walk["foot_sliding_cm"] < 0.5
    assert json.loads((out / "config.json").read_text())["process"]["retarget"]["balance"] == "lipm"
    assert m.meta["scale"]["balance_shift_max"] == pytest.approx(0.25)
    assert 0.0 < m.meta["scale"]["balance_capped_share"] < 0.2


def test_killed_import_resumes_without_redoing_finished_clips(tmp_path):
    """Kill -9 mid-run: what is on disk is complete or absent; a rerun does only the rest."""
    import signal
    import time

    hml, out = tmp_path / "hml", tmp_path / "out"
    names = [f"walk{i}" for i in range(8)]
    feats = joints_to_features(mo.walk(seconds=8.0))
    for n in names:
        write_clip(hml, n, feats, ["a person walks forward"])
    write_split(hml, "train", names)
    cmd = [*rgd_exe(), "data", "import", "humanml3d", str(hml), "--out", str(out),
           "--workers", "1", "--quiet"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sdir = out / "g1" / "status"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(sdir.glob("*.json"))) < 2:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = {p.stem for p in sdir.glob("*.json")}
    assert 2 <= len(done) < len(names)
    for p in (out / "g1").glob("*.npz"):  # nothing half-written looks complete
        G1Motion.load(p)
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    card = json.loads((out / "card.json").read_text())
    assert card["run"]["resumed_skipped"] == len(done)
    assert card["run"]["processed"] == len(names) - len(done)
    assert card["counts"]["kept"] == len(names)
