"""Results that a refactor must not change: every system x method, plain and compensated,
bit for bit against the record (see golden_states.py for how and when it is regenerated)."""

from __future__ import annotations

import numpy as np
import pytest

import golden_states


@pytest.fixture(scope="module")
def record() -> dict[str, np.ndarray]:
    with np.load(golden_states.RECORD) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def fresh() -> dict[str, np.ndarray]:
    return golden_states.run_all()


def test_every_recorded_run_still_exists(record: dict[str, np.ndarray], fresh: dict[str, np.ndarray]) -> None:
    # A method may be added (then it has no record yet); none may disappear.
    assert set(record) <= set(fresh), sorted(set(record) - set(fresh))


def test_results_are_bit_identical_to_the_record(record: dict[str, np.ndarray], fresh: dict[str, np.ndarray]) -> None:
    changed = [k for k in record if not np.array_equal(record[k], fresh[k], equal_nan=record[k].dtype.kind == "f")]
    assert not changed, f"{len(changed)} of {len(record)} recorded arrays changed, e.g. {changed[:5]}"


def test_the_record_covers_a_stopped_orbit(record: dict[str, np.ndarray]) -> None:
    assert "collision" in record["Kepler|yoshida4|compensated|status"]
    assert "collision" in record["TwoBody|leapfrog|plain|status"]
