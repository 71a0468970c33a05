"""The paper's Tables 1 and 3 on the simulated cell: its algorithm in its reported times."""

from __future__ import annotations

import pytest

from engine.reproduce.tables import reproduce_table


@pytest.mark.parametrize("item", ["table1", "table3"])
def test_paper_algorithm_within_35_percent_of_the_paper(item: str) -> None:
    result = reproduce_table(item, runs=10, seed=50)
    for row in result["rows"]:
        assert row["converged"] == "10/10"
        assert row["sim"] == pytest.approx(row["paper"], rel=0.35), row["quantity"]


def test_dpm_is_faster_than_pr_as_in_the_paper() -> None:
    dpm, pr = reproduce_table("table1", runs=8, seed=60)["rows"]
    assert dpm["sim"] < pr["sim"]
