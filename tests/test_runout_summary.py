"""maplang.runout.summary: flow-path medians and per-sample columns against NumPy."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_grid

from maplang import Field
from maplang.runout.summary import column, flow_path_medians, normal_summary


def test_flow_path_medians_exclude_the_zone_and_unreached_cells():
    g = make_grid((6, 8))
    rng = np.random.default_rng(4)
    z = np.cumsum(rng.random((6, 8)) * 3.0, axis=1)[:, ::-1]
    p = rng.random((6, 8))
    h = rng.random((6, 8)) * 2.0
    h[1, 1] = np.nan  # an MV of the mean height counts as 0
    zone = np.zeros((6, 8), bool)
    zone[:, 6:] = True
    theta, hm = flow_path_medians(
        Field.from_numpy(z, like=g),
        Field.from_numpy(p, like=g),
        Field.from_numpy(h, like=g),
        Field.from_numpy(zone, like=g),
    )
    gy, gx = np.gradient(z, g.cellsize)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    path = (p >= 0.5) & ~zone
    assert theta == pytest.approx(np.median(slope[path]), rel=1e-14)
    assert hm == pytest.approx(np.median(np.nan_to_num(h)[path]), rel=1e-14)
    # no reached cell outside the zone: no medians
    none = flow_path_medians(
        Field.from_numpy(z, like=g), Field.from_numpy(p * 0.4, like=g), Field.from_numpy(h, like=g)
    )
    assert none == (None, None)


def test_column_and_normal_summary():
    rows = [{"v": "2.0"}, {"v": "inf"}, {"v": "x"}, {"v": "4.0"}, {"v": "9.0"}, {}]
    v = column(rows, "v")
    np.testing.assert_array_equal(v, [2.0, 4.0, 9.0])
    s = normal_summary(v)
    assert s["n"] == 3 and s["mean"] == pytest.approx(5.0)
    assert s["sd"] == pytest.approx(v.std()) and s["sd_ddof1"] == pytest.approx(v.std(ddof=1))
    assert (s["min"], s["p50"], s["max"]) == (2.0, 4.0, 9.0)
    assert s["p05"] == pytest.approx(np.percentile(v, 5))
    assert np.isnan(normal_summary(np.array([3.0]))["sd_ddof1"])
