"""The run report: every section from a finished run, what is missing said on the page, the CLI's bad input."""

from __future__ import annotations

import html
import json
import re
import shutil
from pathlib import Path

import pytest

from samenav.report.__main__ import main as report_main
from samenav.report.curves import read_csv_log
from samenav.report.page import SECTIONS, build_report

PNG = b"\x89PNG\r\n\x1a\n"


def sections(page: str) -> dict[str, str]:
    """Section id -> its HTML."""
    return dict(re.findall(r'<section id="([a-z]+)">(.*?)</section>', page, flags=re.S))


def images(page: str) -> list[str]:
    return re.findall(r'<img class="figure" src="([^"]+)"', page)


def missing_notes(page: str) -> list[str]:
    return [html.unescape(n) for n in re.findall(r'<p class="missing">([^<]*)</p>', page)]


def test_the_run_writes_a_report_with_every_section(finished_run: Path) -> None:
    index = finished_run / "report" / "index.html"
    assert index.is_file(), "report=true: the run writes its report at the end"
    page = index.read_text()
    found = sections(page)
    assert list(found) == list(SECTIONS)
    assert missing_notes(page) == []  # a finished run with a CSV log, metrics, routing and submissions lacks nothing
    for src in images(page):
        assert "/" not in src and (index.parent / src).read_bytes()[:8] == PNG, src  # relative, beside the page
    for sid, png in (("training", "training.png"), ("validation", "validation.png"), ("routing", "routing.png")):
        assert images(found[sid]) == [png], sid
    metrics = json.loads((finished_run / "metrics.json").read_text())
    assert "val_unseen" in found["metrics"] and f"{metrics['val_unseen/r2r/sr']:.2f}" in found["metrics"]
    episode_pngs = images(found["episodes"])
    assert episode_pngs == ["episode_r2r_0.png", "episode_r2r_1.png", "episode_reverie_0.png", "episode_reverie_1.png"]
    preds = {p["instr_id"]: p for p in json.loads((finished_run / "submissions" / "submit_r2r_val_unseen.json")
                                                  .read_text())}  # fmt: skip
    first = next(iter(preds.values()))
    assert f"stopped at <code>{first['trajectory'][-1][0]}</code>" in found["episodes"]
    assert "train/s0" in found["summary"]  # the run's name (samenav.report.naming)


def test_the_training_log_is_read_as_series(finished_run: Path) -> None:
    log = read_csv_log(finished_run / "csv" / "metrics.csv")
    assert log.problems == []
    steps, loss = log.get("train/loss")
    assert list(steps) == [0, 1] and (loss > 0).all()
    assert log.get("train/lr") is not None and log.get("val_unseen/r2r/sr") is not None


def test_missing_metrics_and_a_damaged_csv_are_named_and_the_rest_is_drawn(finished_run: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    shutil.copytree(finished_run, run, ignore=shutil.ignore_patterns("checkpoints", "report"))
    (run / "metrics.json").unlink()
    csv_path = run / "csv" / "metrics.csv"
    lines = csv_path.read_text().splitlines()
    header = lines[0].split(",")
    bad = ["nan?" if k == "train/lr" else "" for k in header]
    bad[header.index("step")] = "1"
    csv_path.write_text("\n".join([*lines, ",".join(bad), "0,1,2"]) + "\n")  # a bad value, then a cut-off row

    page = build_report(run).read_text()
    notes = missing_notes(page)
    assert any(f"no metrics.json in {run}" in n for n in notes), notes
    assert any(f"line {len(lines) + 1}: train/lr='nan?' is not a number" in n for n in notes), notes
    assert any(f"line {len(lines) + 2}: 3 fields, the header has {len(header)}" in n for n in notes), notes
    found = sections(page)
    assert list(found) == list(SECTIONS)
    assert images(found["training"]) == ["training.png"] and images(found["routing"]) == ["routing.png"]
    assert images(found["episodes"])  # the submissions are still drawn


def test_a_folder_without_anything_is_a_page_of_notes(tmp_path: Path) -> None:
    page = build_report(tmp_path).read_text()
    assert list(sections(page)) == list(SECTIONS) and images(page) == []
    notes = " | ".join(missing_notes(page))
    for what in ("no metrics.json", "no training log", "no routing statistics", "submissions"):
        assert what in notes, what


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert report_main([str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err.strip() == f"error: run folder {tmp_path / 'nowhere'} does not exist"
    assert report_main([str(tmp_path), "colour=red"]) == 2
    assert "valid options: data, episodes, out" in capsys.readouterr().err
    assert report_main([str(tmp_path), "episodes=-1"]) == 2
    assert report_main([str(tmp_path), f"out={tmp_path / 'elsewhere'}"]) == 0
    assert (tmp_path / "elsewhere" / "index.html").is_file()


def test_an_evaluation_run_writes_its_report(tiny_world: Path, tmp_path: Path) -> None:
    from samenav.eval import evaluate
    from samenav.train.config import compose_config

    out = tmp_path / "eval"
    cfg = compose_config("eval", ["profile=smoke", f"data.root={tiny_world}", "policy=random", "splits=[val_unseen]",
                                  "max_episodes=2", "data.val_tasks=[r2r]", "torch_threads=1", "report=true"], out)
    evaluate(cfg)
    page = (out / "report" / "index.html").read_text()
    found = sections(page)
    assert "eval/s0" in found["summary"] and "val_unseen" in found["metrics"]
    assert images(found["episodes"]) == ["episode_r2r_0.png", "episode_r2r_1.png"]
    notes = missing_notes(page)
    assert any("no training log" in n for n in notes) and any("no routing statistics" in n for n in notes)


def test_continuous_tasks_list_their_own_metrics() -> None:
    from samenav.report.page import metric_order

    assert metric_order("objnav_ce") == ("tl", "ne", "sr", "osr", "spl", "soft_spl")  # Habitat's ObjectNav + SoftSPL
    assert "ndtw" in metric_order("r2r_ce") and "soft_spl" not in metric_order("r2r_ce")
