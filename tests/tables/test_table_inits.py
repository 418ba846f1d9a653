"""Where each table row starts: ``init: pretrained`` rows get the profile's cached pretrained checkpoint as
``init_from`` (resolved when the sweep starts), ``init: none`` rows none; each run records its start and the
rendered table names the checkpoint and its pretraining config key, also after the run folders are gone."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from samenav.pretrain.run import pretrained_checkpoint
from samenav.tables.collect import collect_table, recorded_runs
from samenav.tables.render import to_json, to_json_text, to_markdown
from samenav.tables.reproduce import ROOT, BadInput, parse_options, plan, reproduce
from samenav.tables.spec import TableSpec
from samenav.train.results import config_hash


def _starts(job_overrides: tuple[str, ...]) -> list[str]:
    return [o for o in job_overrides if o.startswith("init_from=")]


def test_quick_rows_start_from_the_quick_pretraining(specs: dict[str, TableSpec], tmp_path: Path) -> None:
    todo, done = plan(specs, parse_options(["profile=quick", "seeds=[0]", f"runs_dir={tmp_path}"]))
    assert done == [] and len(todo) == 24
    ckpt = pretrained_checkpoint(["profile=quick"]).resolve()
    for job in todo:
        if job.row.init == "pretrained":
            assert _starts(job.overrides) == [f"init_from={ckpt}"], job.name
            assert job.init == {"mode": "pretrained", "checkpoint": str(ckpt.relative_to(ROOT)),
                                "key": ckpt.parent.name, "pretrain": "python -m samenav.pretrain profile=quick"}
        else:  # Table 1 and "SAME w/o pretrain": no pretrained checkpoint (the latter says init_from=null itself)
            assert job.spec.id == "data_mixture" or job.row.id == "same_wo_pretrain", job.name
            assert _starts(job.overrides) == list(job.row.overrides[:1] if job.row.id == "same_wo_pretrain" else [])
            assert job.init == {"mode": "none"}
    assert ckpt.parent.name.startswith("quick-") and ckpt.parent.parent == ROOT / "data" / "pretrained"


def test_smoke_rows_start_from_the_smoke_pretraining_and_overrides_change_its_key(specs, tmp_path: Path) -> None:
    opts = ["profile=smoke", "tables=[balance]", f"runs_dir={tmp_path}"]
    (job, *_), _ = plan(specs, parse_options(opts))
    assert job.init["key"].startswith("smoke-") and job.init["pretrain"].endswith("profile=smoke cache=true")
    (other, *_), _ = plan(specs, parse_options([*opts, "pretrain_overrides=[proxy.mlm_mask_rate=0.2]"]))
    assert other.init["key"].startswith("smoke-") and other.init["key"] != job.init["key"]
    assert other.init["pretrain"].endswith("cache=true proxy.mlm_mask_rate=0.2")


def test_a_given_checkpoint_is_named_by_its_pretraining_summary(specs, tmp_path: Path) -> None:
    run = tmp_path / "pretrain-run"
    run.mkdir()
    (run / "policy.pt").write_bytes(b"")
    (run / "pretrain.json").write_text(json.dumps({"profile": "full", "key": "0123456789ab", "status": "done"}))
    (job, *_), _ = plan(specs, parse_options(["tables=[balance]", f"runs_dir={tmp_path}",
                                              f"pretrained={run / 'policy.pt'}"]))  # fmt: skip
    assert _starts(job.overrides) == [f"init_from={run / 'policy.pt'}"]
    assert job.init == {"mode": "pretrained", "checkpoint": str(run / "policy.pt"), "key": "full-0123456789ab",
                        "pretrain": None}  # fmt: skip


def test_full_without_its_checkpoint_stops_before_any_row(tmp_path: Path, capsys) -> None:
    opts = parse_options(["profile=full", "tables=[balance]", f"runs_dir={tmp_path / 'runs'}",
                          f"results_dir={tmp_path / 'results'}", "train_module=no_such_module"])  # fmt: skip
    with pytest.raises(BadInput) as err:
        reproduce(opts, log=lambda _: None)
    assert err.value.code == 2
    message = capsys.readouterr().err
    assert "pretrained checkpoint" in message and "does not exist" in message and "pretrained=<policy.pt>" in message
    assert "python -m samenav.pretrain profile=full cache=true" in message
    assert not (tmp_path / "runs").exists() and not (tmp_path / "results").exists()  # nothing trained or written
    with pytest.raises(SystemExit, match="has no pretraining for its `init: pretrained` rows"):
        reproduce(parse_options(["profile=custom", "tables=[balance]", f"runs_dir={tmp_path / 'runs'}",
                                 f"results_dir={tmp_path / 'results'}"]), log=lambda _: None)  # fmt: skip


def test_runs_record_their_start_and_the_table_names_it(specs, tmp_path: Path, monkeypatch) -> None:
    """launcher=inprocess with the trainer replaced by a probe: the record, the note, and the note again from the
    committed JSON once the run folders are gone."""
    import samenav.train.run as train_run

    run = tmp_path / "pretrain-run"
    run.mkdir()
    (run / "policy.pt").write_bytes(b"")
    (run / "pretrain.json").write_text(json.dumps({"profile": "smoke", "key": "feedc0ffee00"}))
    seen: dict[str, object] = {}

    def probe(cfg):
        seen[Path(cfg.paths.output_dir).parent.name] = cfg.init_from
        out = Path(cfg.paths.output_dir)
        config = {"init_from": cfg.init_from, "model": {"text_init": cfg.model.text_init}}
        run_info = {"status": "done", "config": config, "config_hash": config_hash(config)}
        (out / "metrics.json").write_text(json.dumps({"val_unseen/reverie/sr": 1.0, "run": run_info}))
        return {}

    monkeypatch.setattr(train_run, "train", probe)
    results = tmp_path / "results"
    opts = ["launcher=inprocess", "tables=[moe_routing]", f"runs_dir={tmp_path / 'runs'}", f"results_dir={results}",
            f"pretrained={run / 'policy.pt'}"]  # fmt: skip
    summary = reproduce(parse_options([*opts, "only=[moe_routing/same,moe_routing/same_wo_pretrain]"]),
                        log=lambda _: None)  # fmt: skip
    assert seen == {"same": str(run / "policy.pt"), "same_wo_pretrain": None}
    assert [r["init"]["mode"] for r in summary.ran] == ["pretrained", "none"]
    record = json.loads((tmp_path / "runs" / "smoke" / "moe_routing" / "same" / "seed0" / "run.json").read_text())
    assert record["init"] == {"mode": "pretrained", "checkpoint": str(run / "policy.pt"), "key": "smoke-feedc0ffee00",
                              "pretrain": None}  # fmt: skip
    md = (results / "smoke" / "moe_routing.md").read_text()
    pretrained = f"- initialisation — the pretrained checkpoint `smoke-feedc0ffee00` (`{run / 'policy.pt'}`): " \
                 "SAME (multimodal state) (seed 0)\n"  # fmt: skip
    none = "- initialisation — no VLN pretraining (no `init_from`; text encoder: random (`model.text_init=null`)): " \
           "SAME w/o pretrain (seed 0)\n"  # fmt: skip
    assert pretrained in md and none in md and "the spec says" not in md
    rows = {r["id"]: r for r in json.loads((results / "smoke" / "moe_routing.json").read_text())["rows"]}
    assert rows["same"]["init"]["spec"] == "pretrained" and rows["same"]["init"]["runs"]["0"]["key"].endswith("ee00")
    assert rows["same_wo_pretrain"]["init"] == {"spec": "none", "runs": {"0": {"mode": "none", "text_init": None}}}

    shutil.rmtree(tmp_path / "runs")  # a fresh checkout: the tables are re-rendered from their JSON records
    reproduce(parse_options([*opts, "collect_only=true"]), log=lambda _: None)
    again = (results / "smoke" / "moe_routing.md").read_text()
    assert pretrained in again and none in again


def test_a_run_that_did_not_start_where_its_spec_says_is_flagged(specs, write_run, tmp_path: Path) -> None:
    spec = specs["moe_routing"]
    write_run("moe_routing", "same", 0, {"val_unseen/reverie/sr": 40.0}, record={"init": {"mode": "none"}})
    write_run("moe_routing", "token", 0, {"val_unseen/reverie/sr": 30.0})  # recorded before runs recorded a start
    write_run("moe_routing", "text", 0, {"val_unseen/reverie/sr": 35.0},
              record={"init": {"mode": "pretrained", "checkpoint": "data/pretrained/smoke-1/policy.pt",
                               "key": "smoke-1", "pretrain": "python -m samenav.pretrain profile=smoke"}})
    table = collect_table(spec, tmp_path / "runs", "smoke", (0,))
    md = to_markdown(table)
    assert "- initialisation — no VLN pretraining (no `init_from`) (the spec says `init: pretrained`): " \
           "SAME (multimodal state) (seed 0)\n" in md  # fmt: skip
    assert "- initialisation — not recorded (the run's records predate it) (the spec says `init: pretrained`): " \
           "Token-wise: token embedding (seed 0)\n" in md  # fmt: skip
    assert "- initialisation — the pretrained checkpoint `smoke-1` (`data/pretrained/smoke-1/policy.pt`, made by " \
           "`python -m samenav.pretrain profile=smoke`): Task-wise: text [CLS] (seed 0)\n" in md  # fmt: skip
    # the JSON keeps what was known, and a record without it stays "not recorded" when read back
    out = tmp_path / "results"
    out.mkdir()
    (out / "moe_routing.json").write_text(to_json_text(table))
    shutil.rmtree(tmp_path / "runs")
    back = collect_table(spec, tmp_path / "runs", "smoke", (0,), recorded_runs(out, specs, tmp_path / "runs", "smoke"))
    assert [r["init"] for r in to_json(back)["rows"]] == [r["init"] for r in to_json(table)["rows"]]
    assert to_markdown(back).count("- initialisation — ") == 3
