"""The project's own checks (tests/checks.py), on synthetic maps: no GL context needed."""
import numpy as np

import checks


def _two_maps():
    """Two 8 x 8 maps: the first at depth 0.3, the second at 0.7."""
    maps = np.empty((2, 8, 8), np.float32)
    maps[0], maps[1] = 0.3, 0.7
    return maps


def test_a_texel_cannot_match_the_next_map():
    """The last row of map 0 holding map 1's depth: wrong on 8 texels.  Stacked without a
    separator, the position tolerance found 0.7 one row below, in map 1, and let it pass."""
    ref = _two_maps()
    cand = ref.copy()
    cand[0, -1] = 0.7
    result = checks.shadow_maps(ref, cand)
    assert not result and result.failing == 8, result.summary()
    covered_ref = np.ones_like(ref)
    covered_ref[1] = 0.5  # map 1 covered, map 0 empty
    covered = covered_ref.copy()
    covered[0, -1] = 0.5  # the candidate also covers map 0's last row
    assert checks.map_coverage(covered_ref, covered).failing == 8


def test_the_separator_rows_change_nothing_else():
    ref = _two_maps()
    assert checks.shadow_maps(ref, ref.copy()).failing == 0
    assert checks.stacked(ref, 2.0).shape == (17, 8)
    assert np.array_equal(checks.stacked(ref, 2.0)[9:], ref[1])
