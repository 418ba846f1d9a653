"""Every table spec loads, has the paper's shape and numbers, and its claims hold on the paper's own numbers."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from samenav.tables.claims import check_claims
from samenav.tables.spec import SpecError, TableSpec, load_spec, load_specs, parse_spec

# table -> (rows, columns) as in SAME.tex
SHAPES = {
    "data_mixture": (6, 12),
    "moe_routing": (8, 12),
    "moe_position": (3, 12),
    "main": (18, 18),
    "continuous": (8, 5),
    "full": (5, 10),
    "schema": (4, 12),
    "balance": (4, 12),
}


def test_every_table_has_the_papers_shape(specs: dict[str, TableSpec]) -> None:
    assert set(specs) == set(SHAPES)
    for sid, (n_rows, n_cols) in SHAPES.items():
        spec = specs[sid]
        assert (len(spec.rows), len(spec.columns)) == (n_rows, n_cols), sid
        assert all(len(r.paper) == n_cols for r in spec.rows), sid
        assert (spec.reference_row is not None) == (sid != "full"), sid  # full: every row is one run
        assert len({c.key for c in spec.columns}) == n_cols, f"{sid}: duplicate column keys"


def test_paper_numbers_as_printed(specs: dict[str, TableSpec]) -> None:
    same = specs["moe_routing"].row("same")
    assert [p.text for p in same.paper] == [
        "13.51", "2.90", "73.69", "64.92", "16.32", "5.38", "45.67", "37.95", "15.60", "3.10", "71.43", "43.39"
    ]  # fmt: skip
    assert specs["data_mixture"].row("r2r").paper[8].text == "15.30"  # trailing zero kept
    main_same = specs["main"].row("same")
    assert [None if p is None else p.text for p in main_same.paper][:4] == ["6.94", "7.07", "50.5", "51.2"]
    assert specs["main"].row("scalevln_dagger").paper[1] is None  # "-" in the paper
    assert float(specs["full"].row("cvdn").paper[7]) == 7.07


def test_reused_rows_print_the_same_numbers_as_their_source(specs: dict[str, TableSpec]) -> None:
    """The paper prints the SAME ablation row identically in Tables 2, 3, 6, 7: one run backs all four."""
    for spec in specs.values():
        for row in spec.rows:
            if row.reuse is None or row.reuse[0] != "moe_routing":
                continue
            assert row.paper == specs["moe_routing"].row(row.reuse[1]).paper, f"{spec.id}/{row.id}"


def test_every_claim_holds_on_the_papers_numbers(specs: dict[str, TableSpec]) -> None:
    """Guards both the transcription and the predicates: each claim is true of the table it comes from."""
    for spec in specs.values():
        values = {r.id: {c.key_for(r): (None if p is None else float(p)) for c, p in zip(spec.columns, r.paper)}
                  for r in spec.rows}  # fmt: skip
        ranked = tuple(r.id for r in spec.rows if not r.paper_only)
        for result in check_claims(spec.claims, values, ranked):
            assert result.holds is True, f"{spec.id}: {result.claim.text}: {result.detail}"


def test_claims_exist_where_the_paper_makes_them(specs: dict[str, TableSpec]) -> None:
    texts = {sid: [c.text for c in s.claims] for sid, s in specs.items()}
    assert any("best REVERIE SR" in t for t in texts["moe_routing"])
    assert any("DAgger + sequential batches is best" in t for t in texts["schema"])
    assert any("0.2 is worst" in t for t in texts["balance"])
    assert all(texts[t] for t in SHAPES if t != "full")


def _minimal() -> dict:
    return {
        "id": "t",
        "title": "T",
        "paper_label": "tab:t",
        "experiment": "balance",
        "init": "pretrained",
        "groups": [{"label": "R2R", "split": "val_unseen", "task": "r2r", "metrics": ["sr", "spl"]}],
        "rows": [
            {"id": "a", "label": "A", "overrides": ["moe.balance_coef=0.2"], "paper": [[1.0, 2.0]]},
            {"id": "b", "label": "B", "overrides": [], "reference": True, "paper": [[3.0, None]]},
        ],
        "claims": [{"text": "b best", "best": {"row": "b", "key": "val_unseen/r2r/sr"}}],
    }


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d["rows"][0].update(paper=[[1.0]]), "expected 2 numbers"),
        (lambda d: d["rows"][0].update(paper=[[1.0, 2.0], [3.0]]), "one per column group"),
        (lambda d: d["groups"][0].update(metrics=["sr", "succ"]), "unknown ['succ']"),
        (lambda d: d["rows"][0].update(reuse="x/y"), "exactly one of"),
        (lambda d: d["rows"][1].update(id="a"), "duplicate row ids"),
        (lambda d: d["rows"][0].update(id="A-1"), "must match"),
        (lambda d: d["claims"][0]["best"].update(row="zzz"), "unknown row 'zzz'"),
        (lambda d: d["claims"][0]["best"].update(key="val_unseen/r2r/tl"), "not a column"),
        (lambda d: d["claims"][0].update(worst=d["claims"][0]["best"]), "exactly one of best"),
        (lambda d: d.pop("experiment"), "need 'experiment'"),
        (lambda d: d.pop("init"), "run rows need 'init'"),
        (lambda d: d.update(init="scalevln"), "t.yaml.init: expected one of pretrained, none, got 'scalevln'"),
        (lambda d: d["rows"][0].update(init="lxmert"), "rows[a].init: expected one of pretrained, none"),
        (lambda d: d["rows"][0].update(overrides=["init_from=x.pt"]), "rows[a]: 'init: pretrained' gives the row"),
        (lambda d: d["rows"][0].update(overrides=None, paper_only=True, init="none"), "only a run row says"),
    ],
)
def test_malformed_specs_fail_naming_the_field(mutate, message: str) -> None:
    data = _minimal()
    mutate(data)
    with pytest.raises(SpecError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse_spec(data, "t.yaml")


def test_file_name_and_reuse_targets_are_checked(tmp_path: Path) -> None:
    data = _minimal()
    (tmp_path / "other.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError, match="must equal the file name"):
        load_spec(tmp_path / "other.yaml")
    (tmp_path / "other.yaml").unlink()
    data["rows"][0] = {"id": "a", "label": "A", "reuse": "t/nope", "paper": [[1.0, 2.0]]}
    (tmp_path / "t.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(SpecError, match="no row t/nope"):
        load_specs(tmp_path)


def test_every_run_row_says_what_it_starts_from(specs: dict[str, TableSpec]) -> None:
    """Tables 2-4, 6 and 7 start from the VLN-pretrained checkpoint, except "SAME w/o pretrain"; Table 1 from none
    (the paper starts it from LXMERT); a reused row starts where its source does; a paper-only row is never run."""
    inits = {(s.id, r.id): r.init for s in specs.values() for r in s.rows}
    for (table, rid), init in inits.items():
        row = specs[table].row(rid)
        if row.paper_only:
            assert init is None, (table, rid)
        elif row.reuse is not None:
            assert init == inits[row.reuse], (table, rid)
        elif table == "data_mixture" or (table, rid) == ("moe_routing", "same_wo_pretrain"):
            assert init == "none", (table, rid)
        else:
            assert init == "pretrained", (table, rid)
    assert inits["moe_position", "query"] == inits["full", "r2r"] == inits["continuous", "same"] == "pretrained"
    # a row-level init overrides the table's; one without inherits it
    data = _minimal()
    data["rows"][0]["init"] = "none"
    spec = parse_spec(data, "t.yaml")
    assert (spec.init, spec.row("a").init, spec.row("b").init) == ("pretrained", "none", "pretrained")
