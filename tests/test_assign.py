"""Tests for geocage.fleet.assign: exact bottleneck assignment, checked by brute force."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geocage.errors import InfeasibleError, InputError
from geocage.fleet import Assignment, assign_vehicles


def brute_force(eta: np.ndarray) -> tuple[float, float]:
    """(bottleneck, least total among bottleneck-optimal) over every injection."""
    n_vehicles, n_stations = eta.shape
    best = (math.inf, math.inf)
    for perm in itertools.permutations(range(n_vehicles), n_stations):
        vals = eta[list(perm), range(n_stations)]
        if not np.isfinite(vals).all():
            continue
        key = (float(vals.max()), float(vals.sum()))
        if key[0] < best[0] or (key[0] == best[0] and key[1] < best[1]):
            best = key
    return best


@st.composite
def eta_matrices(draw):
    n_stations = draw(st.integers(1, 6))
    n_vehicles = draw(st.integers(n_stations, 7))
    # few distinct values so that ties (the hard part of the tie-break) are common
    values = st.one_of(st.integers(0, 8).map(float), st.just(math.inf))
    cells = draw(st.lists(values, min_size=n_vehicles * n_stations, max_size=n_vehicles * n_stations))
    return np.array(cells).reshape(n_vehicles, n_stations)


def check_consistent(a: Assignment, eta: np.ndarray) -> None:
    n_vehicles, n_stations = eta.shape
    assigned = eta[a.station_vehicle, np.arange(n_stations)]
    assert a.station_vehicle.shape == (n_stations,)
    assert np.unique(a.station_vehicle).size == n_stations
    assert a.bottleneck_eta_s == assigned.max()
    assert a.total_eta_s == pytest.approx(assigned.sum())
    assert sorted(a.unused_vehicles.tolist() + a.station_vehicle.tolist()) == list(range(n_vehicles))


def check_names_a_hall_violation(message: str, eta: np.ndarray) -> None:
    """The error names stations that together reach fewer vehicles than they are."""
    lone = re.search(r"no vehicle can reach station\(s\) \[([\d, ]+)\]", message)
    if lone:
        for j in map(int, lone.group(1).split(",")):
            assert not np.isfinite(eta[:, j]).any()
        return
    hall = re.search(r"stations \[([\d, ]+)\] can only be reached by vehicles \[([\d, ]*)\]", message)
    assert hall, message
    stations = list(map(int, hall.group(1).split(",")))
    vehicles = [int(v) for v in hall.group(2).split(",") if v.strip()]
    reachers = np.flatnonzero(np.isfinite(eta[:, stations]).any(axis=1)).tolist()
    assert reachers == vehicles
    assert len(vehicles) < len(stations)


@settings(max_examples=300, deadline=None)
@given(eta_matrices())
def test_matches_brute_force(eta):
    bottleneck, total = brute_force(eta)
    if math.isinf(bottleneck):
        with pytest.raises(InfeasibleError) as info:
            assign_vehicles(eta)
        check_names_a_hall_violation(str(info.value), eta)
        return
    a = assign_vehicles(eta)
    check_consistent(a, eta)
    assert a.bottleneck_eta_s == bottleneck
    assert a.total_eta_s == pytest.approx(total)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 7), st.integers(0, 2**31 - 1))
def test_random_real_etas_square_and_rectangular(n_stations, seed):
    rng = np.random.default_rng(seed)
    n_vehicles = int(rng.integers(n_stations, 8))
    eta = rng.random((n_vehicles, n_stations)) * 1000.0
    a = assign_vehicles(eta)
    check_consistent(a, eta)
    bottleneck, total = brute_force(eta)
    assert a.bottleneck_eta_s == bottleneck
    assert a.total_eta_s == pytest.approx(total, rel=1e-12)


def test_bottleneck_not_sum_optimal():
    # min-sum would send vehicle 0 to station 0 (1 + 10 = 11) but the latest
    # arrival is then 10; the bottleneck assignment accepts a larger total (12)
    eta = np.array([[1.0, 6.0], [6.0, 10.0]])
    a = assign_vehicles(eta)
    assert a.station_vehicle.tolist() == [1, 0]
    assert a.bottleneck_eta_s == 6.0
    assert a.total_eta_s == 12.0


def test_tie_break_least_total():
    # both assignments have bottleneck 5; the second has the smaller total
    eta = np.array([[5.0, 5.0], [1.0, 5.0]])
    a = assign_vehicles(eta)
    assert a.bottleneck_eta_s == 5.0
    assert a.total_eta_s == 6.0
    assert a.station_vehicle.tolist() == [1, 0]


def test_more_vehicles_chooses_which_go_and_zero_eta_is_an_edge():
    eta = np.array([[0.0, 7.0], [9.0, 9.0], [8.0, 0.0]])
    a = assign_vehicles(eta)
    assert a.station_vehicle.tolist() == [0, 2]
    assert a.unused_vehicles.tolist() == [1]
    assert a.bottleneck_eta_s == 0.0
    assert a.total_eta_s == 0.0


def test_no_stations():
    a = assign_vehicles(np.zeros((3, 0)))
    assert a.station_vehicle.size == 0
    assert a.bottleneck_eta_s == 0.0
    assert a.unused_vehicles.tolist() == [0, 1, 2]


def test_too_few_vehicles():
    with pytest.raises(InfeasibleError, match="needs 5 vehicles, the fleet has 3: add 2"):
        assign_vehicles(np.ones((3, 5)))


def test_unreachable_station_named():
    eta = np.array([[1.0, np.inf, 2.0], [3.0, np.inf, 1.0]])
    eta = np.vstack([eta, [4.0, np.inf, 4.0]])
    with pytest.raises(InfeasibleError, match=r"no vehicle can reach station\(s\) \[1\]"):
        assign_vehicles(eta)


def test_hall_violation_named():
    # stations 0 and 2 can only be reached by vehicle 1
    inf = np.inf
    eta = np.array([[inf, 1.0, inf], [2.0, 3.0, 4.0], [inf, 1.0, inf]])
    with pytest.raises(InfeasibleError, match=r"stations \[0, 2\] can only be reached by vehicles \[1\]"):
        assign_vehicles(eta)


@pytest.mark.parametrize(
    ("eta", "match"),
    [
        (np.ones(3), "2-D"),
        (np.array([[1.0, np.nan]]).T, "eta_s\\[1, 0\\] = nan"),
        (np.array([[-1.0]]), ">= 0"),
    ],
)
def test_bad_input(eta, match):
    with pytest.raises(InputError, match=match):
        assign_vehicles(eta)


def test_large_random_is_consistent_and_beats_lower_bound():
    rng = np.random.default_rng(7)
    eta = rng.random((300, 250)) * 3600.0
    eta[rng.random(eta.shape) < 0.3] = np.inf
    a = assign_vehicles(eta)
    check_consistent(a, eta)
    # every station needs some vehicle: the bottleneck is at least the worst nearest
    assert a.bottleneck_eta_s >= np.min(eta, axis=0).max()
    # and it is optimal: one step below, no full matching exists
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import maximum_bipartite_matching

    below = np.nextafter(a.bottleneck_eta_s, 0.0)
    match = maximum_bipartite_matching(csr_array(below >= eta.T), perm_type="column")
    assert (match < 0).any()
