"""Overlap-free placement (pure)."""

import numpy as np
import pytest

from hl_tasks.layout import Footprint, PlacementError, footprints_overlap, inside_workspace, sample_free_footprint


def test_overlap_of_rotated_rectangles():
    a = Footprint(0.0, 0.0, 0.0, (0.05, 0.01))
    assert footprints_overlap(a, Footprint(0.0, 0.0, np.pi / 2, (0.05, 0.01)))
    assert not footprints_overlap(a, Footprint(0.0, 0.05, 0.0, (0.05, 0.01)))
    assert footprints_overlap(a, Footprint(0.0, 0.025, 0.0, (0.05, 0.01)), gap=0.01)
    # a diagonal rectangle whose bounding circle would overlap, but whose body does not
    assert not footprints_overlap(a, Footprint(0.07, 0.04, np.pi / 4, (0.03, 0.005)))


def test_sampled_footprints_never_overlap_and_stay_inside():
    rng = np.random.RandomState(0)
    placed = []
    for _ in range(6):
        f = sample_free_footprint(rng, (0.04, 0.03), placed, gap=0.01)
        assert inside_workspace(f)
        assert not any(footprints_overlap(f, p, 0.01) for p in placed)
        placed.append(f)


def test_sampling_reports_a_full_workspace():
    rng = np.random.RandomState(0)
    with pytest.raises(PlacementError, match="could not place"):
        sample_free_footprint(rng, (0.3, 0.3), [], tries=20)
