"""Time series at named points (Points parameter -> TimeoutputTimeseries): the CSV convention."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from maplang import DynamicFramework, DynamicModel, Field, Grid, Points, TimeoutputTimeseries
from maplang.framework import ParameterError


class Gauged(DynamicModel):
    gauges = Points("D:15:5;R:5:15", help="gauges")

    def initial(self):
        g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
        # row 0 is the north row (y 10..20): cell (0, 0) holds 1, (1, 1) holds 4
        self.h = Field.from_numpy(np.array([[1.0, 2.0], [3.0, 4.0]]), like=g)
        self.ts = TimeoutputTimeseries("h", self, self.readparameter("gauges", self.h))

    def dynamic(self):
        if self.currentTimeStep() == 2:
            return  # no sample this step: a nan row
        self.ts.sample(self.h + float(self.currentTimeStep()))
        if self.currentTimeStep() == 3:
            self.stop()


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.reader(fh))


def test_named_points_columns_and_missing_step(tmp_path):
    DynamicFramework(Gauged(), 5, out=tmp_path, quiet=True).run()
    rows = _rows(tmp_path / "h.csv")
    assert rows[0] == ["timestep", "D", "R"]
    assert rows[1] == ["1", "5.0", "2.0"]  # D (15, 5) is cell (1, 1) = 4; R (5, 15) is (0, 0)
    assert rows[2][0] == "2" and rows[2][1:] == ["nan", "nan"]
    assert rows[3] == ["3", "7.0", "4.0"]
    assert len(rows) == 4  # stop() at step 3 ends the rows


def test_point_off_the_grid_is_a_parameter_error(tmp_path):
    m = Gauged()
    m.gauges = "D:15:5;far:50:5"
    with pytest.raises(ParameterError, match="'far'"):
        DynamicFramework(m, 2, out=tmp_path, quiet=True).run()
    assert not (tmp_path / "h.csv").exists()
