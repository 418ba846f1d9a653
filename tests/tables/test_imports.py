"""Hydra multirun job folders (``-m +experiment=<table>``) are matched to their table rows by config and copied into
the run layout; infrastructure overrides do not matter, jobs that are no row are skipped. The job folders here hold
the real composed config (``.hydra/config.yaml``) and a metrics file the test writes."""

from __future__ import annotations

import json
from pathlib import Path

from omegaconf import OmegaConf

from samenav.tables.collect import collect_table
from samenav.tables.imports import import_multirun
from samenav.train.config import compose_config


def _job(root: Path, name: str, overrides: list[str]) -> Path:
    job = root / name
    (job / ".hydra").mkdir(parents=True)
    cfg = compose_config("train", overrides, output_dir=job)
    job_cfg = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    OmegaConf.save(job_cfg, job / ".hydra" / "config.yaml")
    (job / ".hydra" / "overrides.yaml").write_text(json.dumps(overrides))
    metrics = {"val_unseen/reverie/sr": float(len(name)), "run": {"status": "done", "wall_time_s": 5.0}}
    (job / "metrics.json").write_text(json.dumps(metrics))
    return job


def test_multirun_jobs_land_in_their_rows(specs, tmp_path: Path) -> None:
    multirun = tmp_path / "multirun"
    base = ["profile=smoke", "seed=1", "logger=csv"]
    start = f"init_from={tmp_path / 'pretrained' / 'policy.pt'}"  # the rows' `init: pretrained` (never loaded here)
    _job(multirun, "0", [*base, "+experiment=balance", "moe.balance_coef=0.2", start])
    _job(multirun, "1", [*base, "+experiment=balance", "moe.balance_coef=0.8", start])  # = Table 2's SAME run
    _job(multirun, "2", [*base, "+experiment=moe_routing", "+experiment/rows/moe_routing=token", start])
    _job(multirun, "3", [*base, "+experiment=balance", "moe.balance_coef=0.3", start])  # no row of the table
    _job(multirun, "4", [*base, "+experiment=balance", "moe.balance_coef=0.5"])  # no pretrained start: not the row
    _job(multirun, "5", [*base, "+experiment=moe_routing", "+experiment/rows/moe_routing=same_wo_pretrain"])
    logs: list[str] = []
    runs = tmp_path / "runs"
    written = import_multirun(multirun, specs, runs, logs.append)
    assert sorted(p.relative_to(runs).as_posix() for p in written) == [
        "smoke/balance/lambda_0_2/seed1", "smoke/moe_routing/same/seed1", "smoke/moe_routing/same_wo_pretrain/seed1",
        "smoke/moe_routing/token/seed1",
    ]  # fmt: skip
    assert any("3: matches 0 rows" in ln for ln in logs) and any("4: matches 0 rows" in ln for ln in logs)
    table = collect_table(specs["balance"], runs, "smoke", (1,))
    status = {r.row.id: r.status for r in table.rows}
    assert status == {"lambda_0_2": "done", "lambda_0_5": "missing", "lambda_0_8": "done", "lambda_1_0": "missing"}
    assert import_multirun(multirun, specs, runs, logs.append) == []  # finished runs are kept, never overwritten
