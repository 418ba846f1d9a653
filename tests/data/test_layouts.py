"""The release layouts (``data/layout=duet|scalevln|same``): the tiny world written in each, read back, checked.

Every command docs/real-data.md shows runs here on files the project makes.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from samenav.data.check import check, main
from samenav.data.layout import DataLayout, available_layouts
from samenav.data.readers import read_episodes
from samenav.sim.graph import Connectivity

LAYOUTS = ("duet", "scalevln", "same")
TASKS = ("r2r", "rxr_en", "reverie", "cvdn", "soon", "objnav", "r2r_ce", "scalevln")


@pytest.fixture(scope="module")
def worlds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The tiny world (seed 0) written in each release layout (about 1.5 s each)."""
    from samenav.world import generate

    return {name: generate("tiny", tmp_path_factory.mktemp(f"world_{name}"), seed=0, layout=name) for name in LAYOUTS}


def test_presets_are_the_hydra_group(tiny_world: Path) -> None:
    from samenav.train.config import compose_config

    assert set(available_layouts()) == {"samenav", *LAYOUTS}
    assert DataLayout.preset("samenav", tiny_world) == DataLayout(tiny_world)  # the default is a preset
    cfg = compose_config("train", ["data/layout=same", "data.layout.view_features=feats/views.hdf5"])
    layout = DataLayout.from_mapping("/data", cfg.data.layout)
    assert layout.name == "same" and layout.path("view_features") == Path("/data/feats/views.hdf5")
    soon = "val_unseen_house_enc_pseudo_obj_ade30k_label.jsonl"
    assert layout.annotations("soon", "val_unseen") == Path("/data/SOON") / soon
    assert layout.annotations("soon", "test") == Path("/data/SOON/test_v2_enc.jsonl")
    assert layout.annotations("r2r", "train") == Path("/data/R2R/R2R_train_mergesim_enc.json")
    assert layout.annotations("objnav", "val_unseen") == Path("/data/MP3D/v1/val")
    # a release's own split name passes through as it is
    assert layout.annotations("soon", "val_train") == Path("/data/SOON/val_train_enc_pseudo_obj_ade30k_label.jsonl")
    assert "test" not in layout.task_splits("rxr_en")  # the SAME release ships no RxR test file
    duet = DataLayout.preset("duet", "/d")
    assert duet.path("view_features") == Path("/d/R2R/features/pth_vit_base_patch16_224_imagenet.hdf5")
    assert duet.annotations("rxr_en", "val_seen") == Path("/d/RxR/annotations/rxr_val_seen_guide_enc_xlmr.jsonl")
    with pytest.raises(ValueError, match=r"unknown layout key 'view_feature'; valid keys: name, connectivity_dir"):
        DataLayout.from_mapping("/d", {"view_feature": "x.hdf5"})
    with pytest.raises(ValueError, match=r"unknown data layout 'hamt'; valid layouts: duet, same, samenav, scalevln"):
        DataLayout.preset("hamt", "/d")


@pytest.mark.parametrize("name", LAYOUTS)
def test_each_layout_reads_back_the_same_episodes(worlds: dict[str, Path], tiny_world: Path, name: str) -> None:
    """The world written in a release's layout holds the episodes of samenav's own, under the release's names."""
    layout, own = DataLayout.preset(name, worlds[name]), DataLayout(tiny_world)
    graphs, own_graphs = Connectivity.load(layout.connectivity), Connectivity.load(own.connectivity)
    for task in TASKS:
        for split in layout.task_splits(task):
            eps = read_episodes(task, split, layout, graphs=graphs)
            ref = read_episodes(task, split, own, graphs=own_graphs)
            assert eps, (task, split)
            if task == "rxr_en" and name == "same":  # SAME's file keys by "{path_id}_{k}" and keeps BERT ids
                assert [(e.path, e.instruction) for e in eps] == [(e.path, e.instruction) for e in ref]
                assert [e.instr_id for e in eps] == [f"{e.path_id}_0" for e in ref]
                assert [e.extra["instruction_id"] for e in eps] == [e.extra["instruction_id"] for e in ref]
            else:
                assert [(e.instr_id, e.path, e.goal_vps, e.instr_encoding) for e in eps] == [
                    (e.instr_id, e.path, e.goal_vps, e.instr_encoding) for e in ref
                ], (task, split)


@pytest.mark.parametrize("name", LAYOUTS)
def test_check_passes_on_each_layout(worlds: dict[str, Path], name: str, capsys: pytest.CaptureFixture) -> None:
    assert main([str(worlds[name]), f"layout={name}"]) == 0
    out = capsys.readouterr().out
    assert f"(layout {name})" in out and "0 missing, 0 malformed" in out
    layout = DataLayout.preset(name, worlds[name])
    assert str(layout.annotations("soon", "val_unseen").relative_to(worlds[name])) in out


def test_same_lmdb_objects_are_the_hdf5_ones(worlds: dict[str, Path], tiny_world: Path) -> None:
    """The ``same`` world's object features are LMDB folders in the release's form; they read back exactly as the
    HDF5 files of samenav's own layout (features, ids, directions, box features), and are byte-deterministic."""
    import numpy as np

    from samenav.sim.features import ObjectStore

    same, own = DataLayout.preset("same", worlds["same"]), DataLayout(tiny_world)
    for task in ("reverie", "soon"):
        lmdb, hdf5 = ObjectStore(same.object_features(task)), ObjectStore(own.object_features(task))
        assert lmdb.format == "lmdb" and hdf5.format == "hdf5" and (same.object_features(task) / "data.mdb").is_file()
        keys = sorted(hdf5.file)
        assert sorted(lmdb.file) == keys and len(keys) > 10
        for key in keys:
            scan, _, vp = key.rpartition("_")
            a, b = lmdb[scan, vp], hdf5[scan, vp]
            assert a.ids == b.ids and len(a) > 0, key
            np.testing.assert_array_equal(a.feats, b.feats)
            np.testing.assert_array_equal(a.directions, b.directions)
            np.testing.assert_allclose(a.boxes, b.boxes, rtol=1e-6, atol=1e-7)
        lmdb.close()
        hdf5.close()


def test_lmdb_view_features_are_written_and_read(tiny_world: Path, tmp_path: Path) -> None:
    """Any feature path may name an LMDB folder (the release's ``MP3D_habitat_clip_b16.lmdb``): the world writes
    its views there, the check passes, and the views read back as the HDF5 ones."""
    import numpy as np

    from samenav.sim.features import FeatureStore
    from samenav.world import generate

    views = "features/img_features/MP3D_habitat_clip_b16.lmdb"
    layout = {**DataLayout.preset("same", "/").config(), "view_features": views}
    root = generate("tiny", tmp_path / "w", seed=0, layout=layout)
    assert (root / views / "data.mdb").is_file()
    assert main([str(root), "layout=same", f"layout.view_features={views}", "tasks=r2r", "splits=val_unseen"]) == 0
    lmdb, hdf5 = FeatureStore(root / views), FeatureStore(DataLayout(tiny_world).path("view_features"))
    keys = sorted(hdf5.file)
    assert sorted(lmdb.file) == keys
    for key in keys:
        scan, _, vp = key.rpartition("_")
        np.testing.assert_array_equal(lmdb[scan, vp], hdf5[scan, vp])


@pytest.mark.slow
def test_one_step_on_the_same_layout(worlds: dict[str, Path], tmp_path: Path) -> None:
    """``data.root=D data/layout=same``: one SOON training step and the final evaluation of REVERIE and SOON read
    the LMDB object features (the predicted objects are ids from them)."""
    from samenav.sim.features import ObjectStore
    from samenav.train.config import compose_config
    from samenav.train.run import train

    overrides = ["profile=smoke", "logger=csv", "trainer.enable_model_summary=false", "torch_threads=1",
                 "data.batch_size=2", "data.val_batch_size=4", f"data.root={worlds['same']}", "data/layout=same",
                 "data=single", "data.train_tasks=soon", "data.val_tasks=[reverie,soon]", "trainer.max_steps=1",
                 "trainer.val_check_interval=1", "eval_max_episodes=3"]  # fmt: skip
    out = tmp_path / "run"
    metrics = train(compose_config("train", overrides, out))
    assert metrics["run"]["status"] == "done" and metrics["run"]["global_step"] == 1
    assert {"val_unseen/reverie/sr", "val_unseen/soon/det_sr"} <= set(metrics)
    preds = json.loads((out / "submissions" / "submit_reverie_val_unseen.json").read_text())
    layout = DataLayout.preset("same", worlds["same"])
    store = ObjectStore(layout.object_features("reverie"))
    scans = {e.instr_id: e.scan for e in read_episodes("reverie", "val_unseen", layout)}
    seen = {i for p in preds for vp, *_ in p["trajectory"] for i in store[scans[p["instr_id"]], vp].ids}
    assert preds and all(str(p["predObjId"]) in seen for p in preds)


def test_check_names_a_missing_and_a_malformed_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from samenav.world import generate

    root = generate("tiny", tmp_path / "same", seed=0, layout="same")
    layout = DataLayout.preset("same", root)
    gone = layout.annotations("soon", "val_unseen")
    gone.unlink()
    broken = layout.annotations("r2r", "val_seen")
    records = json.loads(broken.read_text())
    del records[0]["path"]
    broken.write_text(json.dumps(records))
    assert main([str(root), "layout=same", "tasks=r2r,soon", "splits=val_seen,val_unseen"]) == 2
    out = capsys.readouterr().out
    soon = "SOON/val_unseen_house_enc_pseudo_obj_ade30k_label.jsonl"
    assert f"missing   soon val_unseen        annotations      {soon}" in out
    assert "malformed r2r val_seen" in out and "R2R/R2R_val_seen_enc.json" in out and "field 'path'" in out
    assert "7 checked: 5 ok, 1 missing, 1 malformed" in out
    # samenav's own names are not the SAME release's: every annotation file is missing under the default layout
    findings = check(DataLayout(root), ["r2r"], ["val_unseen"])
    assert [(f.what, f.status) for f in findings] == [
        ("connectivity", "missing"), ("view features", "missing"), ("annotations", "missing")
    ]
    # SAME's LMDB object features: a folder without its database, or a record of another layout, is named
    obj = layout.object_features("reverie")
    assert next(f for f in check(layout, ["reverie"], ["val_unseen"]) if f.what == "object features").ok
    (obj / "data.mdb").unlink()
    finding = next(f for f in check(layout, ["reverie"], ["val_unseen"]) if f.what == "object features")
    assert finding.status == "malformed" and "a folder without data.mdb, so not an LMDB" in finding.detail
    from samenav.sim.lmdb_store import LMDBWriter

    shutil.rmtree(obj)
    writer = LMDBWriter(obj)
    writer.put_many({f"{Connectivity.load(layout.connectivity).scans[0]}_vp": {"fts": [[1.0]], "obj_ids": ["1"]}})
    writer.close()
    finding = next(f for f in check(layout, ["reverie"], ["val_unseen"]) if f.what == "object features")
    assert finding.status == "malformed" and "field 'fts' must be a msgpack-numpy array" in finding.detail
    assert main([str(root), "layout=hamt"]) == 2 and "valid layouts" in capsys.readouterr().err
    assert main([str(root), "task=r2r"]) == 2 and "unknown option 'task'" in capsys.readouterr().err


def test_training_stops_with_the_check_list(worlds: dict[str, Path], tmp_path: Path) -> None:
    """The DataModule the train command builds (``data.root=D data/layout=same``) checks before anything trains."""
    from samenav.errors import ConfigError, DataNotFoundError
    from samenav.train.config import compose_config
    from samenav.train.run import build_datamodule

    root = tmp_path / "same"
    shutil.copytree(worlds["same"], root, copy_function=os.symlink)  # links: removing one leaves the world whole
    (root / "SOON" / "train_enc_pseudo_obj_ade30k_label.jsonl").unlink()
    (root / "RXR-EN" / "RXR-EN_val_unseen_enc.json").unlink()
    cfg = compose_config("train", ["profile=smoke", f"data.root={root}", "data/layout=same"], tmp_path / "run")
    dm = build_datamodule(cfg)
    with pytest.raises(DataNotFoundError) as err:
        dm.setup("fit")
    text = str(err.value)
    assert f"python -m samenav.data.check {root} layout=same" in text
    assert "missing   soon train" in text and "SOON/train_enc_pseudo_obj_ade30k_label.jsonl" in text
    assert "missing   rxr_en val_unseen" in text and dm.train_episodes == {}
    cfg = compose_config("train", ["profile=smoke", f"data.root={root}", "+data.layout.view_feature=x"], tmp_path)
    with pytest.raises(ConfigError, match="unknown layout key 'view_feature'"):
        build_datamodule(cfg)


def test_documented_commands(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """docs/real-data.md: write a world as the SAME release, check it, score a submission on it."""
    from samenav.score import main as score

    root = tmp_path / "same"
    run = subprocess.run([sys.executable, "-m", "samenav.world", "preset=tiny", f"out={root}", "layout=same"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert main([str(root), "layout=same", "tasks=soon,rxr_en", "splits=val_unseen"]) == 0
    layout = DataLayout.preset("same", root)
    episodes = read_episodes("soon", "val_unseen", layout, graphs=Connectivity.load(layout.connectivity))
    preds = []
    for e in episodes:
        centre = e.extra["bboxes"][e.path[-1]]["target"]["center"]
        direction = [centre["heading"] % (2 * math.pi) / (2 * math.pi), (centre["elevation"] + math.pi) / (2 * math.pi)]
        preds.append({"instr_id": e.instr_id, "trajectory": [[vp, 0.0, 0.0] for vp in e.path],
                      "pred_obj_direction": direction})  # fmt: skip
    path = tmp_path / "soon_preds.json"
    path.write_text(json.dumps(preds))
    capsys.readouterr()
    args = ["--data-dir", str(root), "--layout", "same", "--task", "soon", "--split", "val_unseen", "--preds",
            str(path)]  # fmt: skip
    assert score(args) == 0
    scores = json.loads(capsys.readouterr().out)
    assert scores["sr"] == 100.0 and scores["det_sr"] == 100.0 and scores["num_episodes"] == len(episodes)
    # RxR keyed as VLN-HAMT / DUET write it ({path_id}_{instruction_id}) scores on the SAME release's file too
    rxr = read_episodes("rxr_en", "val_unseen", layout, graphs=Connectivity.load(layout.connectivity))
    path.write_text(json.dumps([{"instr_id": f"{e.path_id}_{e.extra['instruction_id']}",
                                 "trajectory": [[vp, 0.0, 0.0] for vp in e.path]} for e in rxr]))  # fmt: skip
    assert score([*args[:4], "--task", "rxr_en", "--split", "val_unseen", "--preds", str(path)]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["sr"] == 100.0 and "VLN-HAMT / DUET" in err


def test_real_data_tables_are_the_presets() -> None:
    """docs/real-data.md lists, per layout, exactly what ``needed_files`` derives from the preset."""
    from samenav.data.check import needed_files

    text = (Path(__file__).resolve().parents[2] / "docs" / "real-data.md").read_text(encoding="utf-8")
    for name in available_layouts():
        section = re.search(rf"\n### {name}( \(default\))?\n(.*?)\n#", text, re.S).group(2)
        listed = [line.split(None, 1) if not line.startswith("    every task") else ["every task", line[16:]]
                  for line in section.splitlines() if line.startswith("    ")]  # fmt: skip
        assert [(t, f.strip()) for t, f in listed] == needed_files(DataLayout.preset(name, "D")), name


def test_check_takes_layout_overrides(worlds: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """``layout.KEY=VALUE`` on the check's command line, as docs/real-data.md shows it."""
    root = tmp_path / "duet"
    shutil.copytree(worlds["duet"], root, copy_function=os.symlink)
    views = root / "R2R" / "features"
    (views / "pth_vit_base_patch16_224_imagenet.hdf5").rename(views / "my_views.hdf5")
    assert main([str(root), "layout=duet", "tasks=r2r"]) == 2
    assert "missing   shared                 view features" in capsys.readouterr().out
    assert main([str(root), "layout=duet", "layout.view_features=R2R/features/my_views.hdf5", "tasks=r2r"]) == 0


def test_the_embedded_world_is_generated_in_the_layout_asked_for(worlds: dict[str, Path], tmp_path: Path) -> None:
    from samenav.errors import DataNotFoundError
    from samenav.world.source import ensure_world

    root = ensure_world(tmp_path / "w", "tiny", 0, DataLayout.preset("scalevln", tmp_path / "w"))
    assert (root / "R2R" / "features" / "clip_vit-b16_mp3d_hm3d_gibson.hdf5").is_file()
    assert ensure_world(root, "tiny", 0, DataLayout.preset("scalevln", root)) == root  # reused as it is
    differs = r"name, reverie_obj_features, rxr_en, scalevln, splits, view_features"
    with pytest.raises(DataNotFoundError, match=rf"written in layout 'scalevln' \(differs from data.layout 'samenav' "
                                                rf"in {differs}\)"):
        ensure_world(root, "tiny", 0)
    with pytest.raises(DataNotFoundError, match=r"layout 'same' \(differs .* in connectivity_dir"):
        ensure_world(worlds["same"], "tiny", 0, DataLayout.preset("duet", worlds["same"]))
