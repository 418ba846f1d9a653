"""Each proxy task's inputs, head and loss on the tiny world: SAP's labels are the expert's actions, OG's the
target object, MRC's the masked views' class distributions, MLM's the masked word pieces (conditioned on the
trajectory's panoramas)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch

from samenav.agent.expert import IGNORE_INDEX
from samenav.models import build_policy
from samenav.pretrain.heads import PretrainHeads
from samenav.pretrain.tasks import PROXY_TASKS, check_tasks, draw_task, local_labels, run_task, tasks_for
from samenav.sim.view_classes import ViewClassStore


@pytest.fixture
def model(view_classes_file):
    torch.manual_seed(0)
    policy = build_policy("tiny")
    heads = PretrainHeads(policy, mlm=True, mrc_classes=ViewClassStore(view_classes_file).num_classes, num_heads=4,
                          ffn_size=128, dropout=0.1, attn_dropout=0.1, eps=1e-12)  # fmt: skip
    return policy, heads


def _run(task, model, dm, source, n=6, seed=0, view_classes=None, record=None):
    policy, heads = model
    episodes = dm.train_episodes[source][:n]
    return run_task(task, policy, heads, dm.resources.env(source), episodes, np.random.default_rng(seed),
                    graphs=dm.resources.graphs, view_classes=view_classes, record=record), episodes  # fmt: skip


def test_sap_labels_are_the_expert_actions(model, world_data):
    record: list[dict] = []
    result, episodes = _run("sap", model, world_data, "r2r", n=16, record=record)
    kinds = {"end": 0, "on": 0, "off": 0}
    for trace in record:
        step = trace["step"]
        for b, label, vp, local, route, off in zip(trace["elems"], trace["labels"], trace["label_vps"],
                                                   trace["local_labels"], trace["routes"], trace["off_path"]):
            path, graph = episodes[b].path, world_data.resources.graphs[episodes[b].scan]
            if off:  # walked the shortest way to a viewpoint off the path: the "spl" expert heads for the goal
                kinds["off"] += 1
                assert route[0] == path[0] and route[-1] not in path and step == len(route) - 1
                if path[-1] not in route:
                    assert label > 0 and graph.distance(vp, path[-1]) < graph.distance(route[-1], path[-1])
            elif step == len(path) - 1:
                kinds["end"] += 1
                assert label == 0 and local == 0  # at the path end the expert stops
            else:
                kinds["on"] += 1
                assert route == path and vp == path[step + 1]  # the next path viewpoint ...
                assert local > 0  # ... a navigable view of the current panorama
    assert sum(kinds.values()) == len(episodes) == result.count and all(kinds.values()), kinds
    assert result.loss.item() > 0 and result.loss.requires_grad


def test_sap_end_shares(world_data):
    from samenav.pretrain.tasks import plan_walks

    episodes = world_data.train_episodes["r2r"] * 10
    plan = plan_walks("sap", episodes, world_data.resources.graphs, np.random.default_rng(0), (0.2, 0.4, 0.4))
    last = np.array([len(e.path) - 1 for e in episodes])
    at_end = (~plan.off_path) & (plan.steps == last)
    assert 0.35 < plan.off_path.mean() < 0.45 and 0.15 < at_end.mean() < 0.25  # 680 draws: +- 2.5 sd
    with pytest.raises(ValueError, match="sap_ends"):
        plan_walks("sap", episodes[:1], world_data.resources.graphs, np.random.default_rng(0), (1, 0))


def test_local_labels_map_global_nodes_to_their_views():
    nav = SimpleNamespace(
        local_to_global=torch.tensor([[0, -1, 2, 3, -1], [0, 1, -1, -1, -1], [0, 4, 4, -1, -1]]),
        local_nav_mask=torch.tensor([[1, 0, 1, 1, 0], [1, 1, 0, 0, 0], [1, 0, 1, 0, 0]], dtype=torch.bool),
    )
    assert local_labels(nav, np.array([3, 0, 4])).tolist() == [3, 0, 2]  # the first navigable view of the node
    assert local_labels(nav, np.array([5, IGNORE_INDEX, 2])).tolist() == [IGNORE_INDEX] * 3


def test_og_label_is_the_target_object(model, world_data):
    record: list[dict] = []
    result, episodes = _run("og", model, world_data, "reverie", n=8, record=record)
    labelled = 0
    for trace in record:
        assert trace["step"] == len(episodes[trace["elems"][0]].path) - 1  # read at the path end
        for b, target, obj in zip(trace["elems"], trace["targets"], trace["target_ids"]):
            if target != IGNORE_INDEX:
                assert obj == str(episodes[b].obj_id)
                labelled += 1
    assert labelled == result.count > 0


def test_mrc_targets_are_the_masked_views_distributions(model, world_data, view_classes_file):
    store = ViewClassStore(view_classes_file)
    record: list[dict] = []
    result, episodes = _run("mrc", model, world_data, "r2r", view_classes=store, record=record)
    picked = sum(int(t["picked"].sum()) for t in record)
    assert picked == result.count > 0
    for trace in record:
        assert trace["picked"].any(axis=1).all()  # at least one masked view per panorama
        assert all(trace["step"] == len(episodes[b].path) - 1 for b in trace["elems"])  # the trajectory's last
        np.testing.assert_allclose(trace["targets"].sum(1), 1.0, atol=1e-5)
    assert result.loss.item() >= 0  # a KL divergence


def test_mlm_predicts_masked_tokens_from_the_trajectory(model, world_data):
    policy, heads = model
    record: list[dict] = []
    result, episodes = _run("mlm", model, world_data, "r2r", record=record)
    labels = np.concatenate([t["text_labels"][t["text_labels"] != IGNORE_INDEX] for t in record])
    assert len(labels) == result.count > 0
    for trace in record:  # the whole trajectory: read at the path end
        assert all(trace["step"] == len(episodes[b].path) - 1 for b in trace["elems"])
    result.loss.backward()
    assert heads.mlm is not None and heads.mlm.word_embeddings[0] is policy.text_embeddings.word_embeddings  # tied
    # the text is conditioned on the panoramas: MLM trains the panorama encoder and both branches' cross-attention
    assert policy.pano_embeddings.img_linear.weight.grad.abs().sum() > 0
    assert policy.global_branch.layers[0].cross_attn.attn.query.weight.grad.abs().sum() > 0
    assert policy.local_branch.layers[0].cross_attn.attn.query.weight.grad.abs().sum() > 0


def test_task_names_and_mix():
    with pytest.raises(ValueError, match="valid tasks: mlm, mrc, sap, og"):
        check_tasks({"itm": 1.0})
    with pytest.raises(ValueError, match="at least one > 0"):
        check_tasks({"mlm": 0})
    assert PROXY_TASKS == ("mlm", "mrc", "sap", "og")
    tasks = check_tasks({"mlm": 1, "mrc": 1, "sap": 2, "og": 1})
    assert tasks_for({"r2r"}, tasks, mrc_available=False) == {"mlm": 1.0, "sap": 2.0}  # og needs target objects
    assert set(tasks_for({"reverie", "soon"}, tasks, mrc_available=True)) == set(PROXY_TASKS)
    rng = np.random.default_rng(0)
    draws = [draw_task({"mlm": 1.0, "sap": 3.0}, rng) for _ in range(2000)]
    assert 0.72 < draws.count("sap") / len(draws) < 0.78


def test_object_targets_are_distributions_that_peak_at_the_objects_category(tiny_world):
    """The world's classifier on its REVERIE object features: each object's distribution over the view targets'
    classes puts most mass on the category the world gave it (BBoxes.json's name)."""
    import json

    import h5py

    from samenav.data.layout import DataLayout
    from samenav.pretrain.data import ObjectClasses
    from samenav.world import catalog
    from samenav.world.writers.view_classes import class_names

    classes = ObjectClasses(tiny_world, 0.1)
    assert classes.classes == class_names() and classes.num_classes == len(class_names())
    # hand-built: an object whose feature is a class's vocabulary vector is classified as that class
    pick = [classes.classes.index(c) for c in classes.classes if c.startswith("object:")][:3]
    probs = classes(classes.vectors[pick] * 2.0)
    np.testing.assert_allclose(probs.sum(1), 1.0, atol=1e-5)
    assert probs.argmax(1).tolist() == pick
    by_name = {catalog.object_name(c): c for c in catalog.CATEGORIES}  # BBoxes.json names objects by text name
    layout = DataLayout(tiny_world)
    names = json.loads(layout.path("reverie_bboxes").read_text())
    checked = 0
    with h5py.File(layout.object_features("reverie"), "r") as f:
        for key in sorted(f)[:20]:
            ids = [i.decode() if isinstance(i, bytes) else str(i) for i in f[key].attrs["obj_ids"]]
            if not ids:
                continue
            probs = classes(np.asarray(f[key]))
            np.testing.assert_allclose(probs.sum(1), 1.0, atol=1e-5)
            named = [j for j, i in enumerate(ids) if i in names.get(key, {})]  # BBoxes.json: the objects within 3 m
            want = [classes.classes.index(f"object:{by_name[names[key][ids[j]]['name']]}") for j in named]
            assert probs[named].argmax(1).tolist() == want, key
            checked += len(named)
    assert checked > 0


def _obj_run(model, world_data, view_classes_file, rate):
    """MRC on REVERIE episodes; also the panorama inputs the policy read at each step of the walk."""
    from samenav.pretrain.data import ObjectClasses

    policy, heads = model
    seen = []
    encode = policy.encode_panorama

    def spy(inputs):
        seen.append(inputs)
        return encode(inputs)

    policy.encode_panorama = spy
    record: list[dict] = []
    episodes = world_data.train_episodes["reverie"][:6]
    try:
        result = run_task("mrc", policy, heads, world_data.resources.env("reverie"), episodes,
                          np.random.default_rng(0), graphs=world_data.resources.graphs,
                          view_classes=ViewClassStore(view_classes_file), mrc_obj_mask_rate=rate,
                          object_classes=ObjectClasses(world_data.root, 0.1), record=record)  # fmt: skip
    finally:
        del policy.encode_panorama
    return result, record, seen, episodes


def test_mrc_masks_objects_and_predicts_their_classes(model, world_data, view_classes_file):
    with_objects, record, seen, episodes = _obj_run(model, world_data, view_classes_file, 0.15)
    views_only, plain, seen_plain, _ = _obj_run(model, world_data, view_classes_file, None)
    views = sum(int(t["picked"].sum()) for t in record)
    objects = sum(int(t["picked_objects"].sum()) for t in record)
    assert objects > 0 and with_objects.count == views + objects  # one loss term per masked view and object
    assert views_only.count == views and all("picked_objects" not in t for t in plain)
    ends = np.array([len(e.path) - 1 for e in episodes])
    # objects are drawn after the views: the first readout step masks the same views either way
    np.testing.assert_array_equal(record[0]["picked"], plain[0]["picked"])
    for trace in record:
        picked = trace["picked_objects"]
        np.testing.assert_allclose(trace["object_targets"].sum(1), 1.0, atol=1e-5)
        assert len(trace["object_targets"]) == picked.sum()
        rows = np.flatnonzero(ends >= trace["step"]).tolist()  # the batch rows still walking at this step
        pos = torch.tensor([rows.index(b) for b in trace["elems"]])
        mask = seen[trace["step"]].obj_mask[pos].numpy()
        assert (picked <= mask).all() and picked[mask.any(1)].any(1).all()  # real objects, one per panorama at least
        masked = seen[trace["step"]].obj_feats[pos].numpy()
        raw = seen_plain[trace["step"]].obj_feats[pos].numpy()
        assert (masked[picked] == 0).all() and (raw[picked] != 0).any()  # the picked objects' features zeroed
        np.testing.assert_array_equal(masked[~picked], raw[~picked])  # the others kept
    policy, heads = model
    with pytest.raises(ValueError, match="mrc_obj_mask_rate needs per-object class targets"):
        run_task("mrc", policy, heads, world_data.resources.env("reverie"), episodes[:2], np.random.default_rng(0),
                 graphs=world_data.resources.graphs, view_classes=ViewClassStore(view_classes_file),
                 mrc_obj_mask_rate=0.15)  # fmt: skip


def test_object_targets_come_from_the_worlds_own_classifier_only(tiny_world, view_classes_file):
    from samenav.pretrain.data import PretrainDataModule

    assert PretrainDataModule(sources={"reverie": 1}, root=tiny_world, mrc_targets=view_classes_file).object_classes \
        is None  # targets from a file: no per-object file to go with them  # fmt: skip
