"""The shipped families sample cases the scenario loader accepts, deterministically."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from safetouch.errors import SweepError
from safetouch.sim.scenario import load_scenario
from safetouch.sweep.family import available_families, load_family, sample_case
from safetouch.sweep.toml_out import dumps

FAMILIES = ["impacts", "pinches", "reaches", "touches"]


def test_the_four_families_ship() -> None:
    assert available_families() == FAMILIES


@pytest.mark.parametrize("name", FAMILIES)
@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**31 - 1), index=st.integers(0, 99_999))
def test_every_sampled_case_loads(name: str, seed: int, index: int, tmp_path: Path) -> None:
    """The case, written as a file, is what was sampled and passes every loader check
    (a refused case would be a bug of the sampler); the same draw gives the same case."""
    family = load_family(name)
    case = sample_case(family, seed, index)
    path = tmp_path / f"{case['name']}.toml"
    path.write_text(dumps(case, "a header\nline two"), "utf-8")
    assert tomllib.loads(path.read_text("utf-8")) == case
    scenario = load_scenario(path)
    assert scenario.skin.seed == case["skin"]["seed"]
    assert (scenario.human is None) == (family.person == "none")
    assert sample_case(family, seed, index) == case


def test_cases_differ_and_cover_the_robots() -> None:
    family = load_family("touches")
    cases = [sample_case(family, 7, i) for i in range(12)]
    assert len({tuple(c["start"]) for c in cases}) == 12
    assert {c["robot"] for c in cases} == {"cora", "iiwa14"}
    assert {c["human"]["cuff"] for c in cases} == {"upper_arm_cuff", "forearm_cuff"}


def test_family_errors_name_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('kind = "dance"\n[[setups]]\nrobot = "cora"\nstart = [0.0]\n')
    with pytest.raises(SweepError, match=r"bad.toml: kind: 'dance': expected one of press"):
        load_family(bad)
    bad.write_text('kind = "none"\nsetup = 1\n')
    with pytest.raises(SweepError, match=r"bad.toml: setup: unknown field"):
        load_family(bad)
    with pytest.raises(SweepError, match=r"unknown family 'nope'"):
        load_family("nope")


def test_the_skin_table_is_checked(tmp_path: Path) -> None:
    """``[skin]`` of a case: the board's seed and pad faults, checked like every field."""
    from safetouch.errors import ScenarioError

    base = 'name = "s"\nduration = 1.0\nstart = [0.0, -1.2, 0.7, 0.3, 1.2, 0.4, 0.6, 0.0]\n'
    path = tmp_path / "s.toml"
    for skin, error in (
        ("[skin]\nseed = -1\n", r"skin\.seed: expected an integer ≥ 0"),
        ('[[skin.faults]]\npad = 1\nfault = "melted:x"\n', r"skin\.faults\[0\]\.fault: 'melted:x'"),
        ('[[skin.faults]]\npad = 999\nfault = "open:x"\n', r"skin\.faults\[0\]\.pad: 999: cora's"),
        ("[skin]\ncolour = 1\n", r"skin\.colour: unknown field"),
    ):
        path.write_text(base + skin)
        with pytest.raises(ScenarioError, match=error):
            load_scenario(path)
    path.write_text(
        base + '[skin]\nseed = 4\n[[skin.faults]]\nt = 0.2\npad = 3\nfault = "open:y"\n'
    )
    assert load_scenario(path).skin.faults == ((0.2, 3, "open:y"),)
