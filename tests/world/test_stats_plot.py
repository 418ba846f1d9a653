"""The stats command reports every task near the paper's statistics; the plot command draws a house with a path."""

from __future__ import annotations

from pathlib import Path

import pytest

from samenav.world import stats
from samenav.world.plot import main as plot_main
from samenav.world.plot import plot


@pytest.fixture(scope="module")
def rows(tiny_world: Path) -> dict[tuple[str, str], stats.Row]:
    return {(r.task, r.split): r for r in stats.collect(tiny_world)}


def test_every_task_has_training_statistics(rows: dict[tuple[str, str], stats.Row]) -> None:
    for task in stats.PAPER:
        row = rows[(task, "train")]
        assert row.episodes > 0 and row.words > 0 and row.vocab > 0, task


def test_statistics_sit_near_the_papers(rows: dict[tuple[str, str], stats.Row]) -> None:
    r2r = rows[("r2r", "train")]
    assert 25 <= r2r.words <= 45 and 5 <= r2r.steps <= 7.5 and 8 <= r2r.metres <= 13
    reverie = rows[("reverie", "train")]
    assert 14 <= reverie.words <= 28 and reverie.steps_min >= 4 and reverie.steps_max <= 7
    soon = rows[("soon", "train")]
    assert 38 <= soon.words <= 56 and 6 <= soon.steps <= 13 and soon.steps_min >= 2 and soon.steps_max <= 21
    assert rows[("objnav", "train")].steps >= 12  # exploratory demonstrations, not shortest paths
    assert rows[("rxr_en", "train")].words > 2 * r2r.words


def test_stats_command_prints_a_table(tiny_world: Path, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert stats.main([str(tiny_world), "--tasks", "r2r", "soon", "--json", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    assert "| r2r | train |" in out and "| soon | val_unseen |" in out and "47 words" in out
    assert (tmp_path / "s.json").is_file()
    assert stats.main([str(tmp_path)]) == 2
    assert "no connectivity folder" in capsys.readouterr().err


def test_plot_draws_a_png(tiny_world: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = plot(tiny_world, instr_id="1_0", task="r2r", out=tmp_path / "h.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plot_main([str(tiny_world), "instr_id=1_0", "colour=red"]) == 2
    assert "valid options: scan, instr_id, task, split, preds, out" in capsys.readouterr().err
    assert plot_main([str(tiny_world), "scan=nowhere"]) == 2
    assert "scan 'nowhere' has no connectivity" in capsys.readouterr().err
