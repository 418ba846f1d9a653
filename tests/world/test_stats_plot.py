"""The stats command reports every task near the paper's statistics; the plot command draws a house with a path and
overlays a submission's predicted path, refusing one of another split or world."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from samenav.data.layout import DataLayout
from samenav.sim.graph import Connectivity
from samenav.world import stats
from samenav.world.build import rebuild_house
from samenav.world.plot import figure, find_episode, plot
from samenav.world.plot import main as plot_main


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


def _segments(lines: list) -> set[tuple[tuple[float, float], tuple[float, float]]]:
    """The drawn segments of polylines whose runs are separated by NaN rows, as rounded point pairs."""
    out = set()
    for line in lines:
        xy = np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float)
        for a, b in itertools.pairwise(xy):
            if not (np.isnan(a).any() or np.isnan(b).any()):
                out.add((tuple(np.round(a, 6)), tuple(np.round(b, 6))))
    return out


def test_predicted_path_overlay_follows_the_trajectory(tiny_world: Path) -> None:
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    ep = find_episode(layout, graphs, "1_0", "r2r", "train")
    graph = graphs[ep.scan]
    far = max(graph.viewpoints, key=lambda v: graph.distance(ep.start_vp, v))
    vps = graph.shortest_path(ep.start_vp, far)
    vps = [*vps, *reversed(vps[:-1])]  # out and back: every segment drawn, the stop back at the start
    fig = figure(graph, rebuild_house(tiny_world, ep.scan), ep, vps)
    drawn = [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == "predicted"]
    pos = graph.positions[:, :2]
    want = {(tuple(np.round(pos[graph.index[a]], 6)), tuple(np.round(pos[graph.index[b]], 6)))
            for a, b in itertools.pairwise(vps)}  # fmt: skip
    assert drawn and _segments(drawn) == want
    stops = [c for ax in fig.axes for c in ax.collections if c.get_label() == "stopped"]
    assert len(stops) == 1 and np.allclose(stops[0].get_offsets()[0], pos[graph.index[vps[-1]]])
    plt.close(fig)


def test_preds_of_another_split_or_world_are_refused(tiny_world: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    ep = find_episode(layout, graphs, "1_0", "r2r", "train")
    good = tmp_path / "submit_r2r_train.json"
    good.write_text(json.dumps([{"instr_id": "1_0", "trajectory": [[ep.start_vp, 0.0, 0.0]]}]))
    out = tmp_path / "ok.png"
    assert plot_main([str(tiny_world), "instr_id=1_0", f"preds={good}", f"out={out}"]) == 0 and out.is_file()
    capsys.readouterr()

    other_split = tmp_path / "submit_r2r_test.json"
    other_split.write_text(good.read_text())
    out = tmp_path / "no.png"
    assert plot_main([str(tiny_world), "instr_id=1_0", "split=train", f"preds={other_split}", f"out={out}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: preds {other_split} is a submission for split test, the episode is in train"]
    other_world = tmp_path / "mine.json"
    other_world.write_text(json.dumps([{"instr_id": "1_0", "trajectory": [["elsewhere", 0.0, 0.0]]}]))
    assert plot_main([str(tiny_world), "instr_id=1_0", "task=r2r", f"preds={other_world}", f"out={out}"]) == 2
    assert "visits viewpoint 'elsewhere', not in scan" in capsys.readouterr().err
    not_in = tmp_path / "other.json"
    not_in.write_text(json.dumps([{"instr_id": "9_9", "trajectory": [[ep.start_vp, 0.0, 0.0]]}]))
    assert plot_main([str(tiny_world), "instr_id=1_0", "task=r2r", f"preds={not_in}", f"out={out}"]) == 2
    assert "has no prediction for instr_id '1_0'" in capsys.readouterr().err
    assert not out.exists()  # nothing drawn


def test_a_continuous_trace_is_drawn_point_by_point_and_a_foreign_one_is_refused(tiny_world: Path) -> None:
    from samenav.data.readers import read_episodes
    from samenav.sim.coords import to_habitat
    from samenav.world.plot import check_trace

    layout = DataLayout(tiny_world)
    graphs = Connectivity.load(layout.connectivity)
    ep = next(e for e in read_episodes("r2r_ce", "val_unseen", layout, graphs=graphs) if len(e.path) > 2)
    graph = graphs[ep.scan]
    ground = graph.positions.copy()
    ground[:, 2] -= graph.heights
    walk = [ground[graph.index[v]] for v in ep.path]  # the reference viewpoints' floor points, as Habitat positions
    positions = [json.loads(json.dumps(ep.extra["start_position"])), *(to_habitat(p) for p in walk[1:])]
    preds = {ep.instr_id: {"instr_id": ep.instr_id, "positions": positions, "trajectory": []}}
    trace = check_trace(Path("submit_r2r_ce_val_unseen.json"), preds, ep)
    fig = figure(graph, rebuild_house(tiny_world, ep.scan), ep, None, trace=trace)
    drawn = np.concatenate([ln.get_xydata() for ax in fig.axes for ln in ax.get_lines()
                            if ln.get_label() == "predicted"])  # fmt: skip
    drawn = drawn[~np.isnan(drawn).any(axis=1)]
    assert np.allclose(np.unique(drawn.round(3), axis=0), np.unique(trace[:, :2].round(3), axis=0))
    stops = [c for ax in fig.axes for c in ax.collections if c.get_label() == "stopped"]
    assert len(stops) == 1 and np.allclose(stops[0].get_offsets()[0], trace[-1, :2])
    plt.close(fig)

    shifted = {ep.instr_id: {**preds[ep.instr_id], "positions": [[p[0] + 5.0, p[1], p[2]] for p in positions]}}
    with pytest.raises(ValueError, match="from the episode's start"):
        check_trace(Path("submit_r2r_ce_val_unseen.json"), shifted, ep)
    with pytest.raises(ValueError, match="a submission for task r2r"):
        check_trace(Path("submit_r2r_val_unseen.json"), preds, ep)
