"""maplang.framework.fosm: FOSM moments and derivatives of a collected output by dry re-runs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from maplang import (
    DynamicFramework,
    DynamicModel,
    Field,
    Grid,
    MonteCarloFramework,
    MonteCarloModel,
    Normal,
    Parameter,
    TimeoutputTimeseries,
)
from maplang.framework import FrameworkError
from maplang.framework.fosm import derivative, design_moments, evaluate, fosm


class Growth(DynamicModel, MonteCarloModel):
    """y = a^2 x + b t at step t; x a fixed map."""

    a = Parameter(2.0, dist=Normal(2.0, 0.3))
    b = Parameter(1.0, dist=Normal(1.0, 0.5))

    def initial(self):
        g = Grid.from_origin(0.0, 20.0, 10.0, (2, 2))
        self.x = Field.from_numpy(np.array([[1.0, 2.0], [3.0, np.nan]]), like=g)
        self.ts = TimeoutputTimeseries("y", self)

    def dynamic(self):
        y = self.a**2 * self.x + self.b * self.currentTimeStep()
        self.report(y, "y")
        self.ts.sample(y)
        self.collect(y, "y")

    def postmcloop(self):
        self.res = fosm(self, "y")
        self.moments = design_moments(self)
        self.da = derivative(self, "y", "a", h=0.1)
        self.report(self.res.probability_below(10.0), "p_below")


def _run(tmp_path, n=40):
    m = Growth()
    MonteCarloFramework(DynamicFramework(m, 3), n, seed=2, out=tmp_path, quiet=True).run()
    return m


def test_fosm_moments_and_derivative(tmp_path):
    m = _run(tmp_path)
    (ma, sa), (mb, sb) = m.moments["a"], m.moments["b"]
    assert sa == pytest.approx(0.3, rel=0.2) and sb == pytest.approx(0.5, rel=0.2)
    x = np.array([[1.0, 2.0], [3.0, np.nan]])
    # mean: y at the design means, final step t = 3
    np.testing.assert_allclose(m.res.mean.values, ma**2 * x + mb * 3, rtol=1e-12)
    # central differences at +-sd are exact for y quadratic in a, linear in b
    da_sd = ((ma + sa) ** 2 - (ma - sa) ** 2) / 2 * x
    np.testing.assert_allclose(m.res.terms["a"].values, da_sd, rtol=1e-10)
    np.testing.assert_allclose(m.res.terms["b"].values, np.where(np.isnan(x), np.nan, sb * 3))
    np.testing.assert_allclose(m.res.sd.values, np.hypot(da_sd, sb * 3), rtol=1e-10)
    # dy/da = 2 a x at the model's a = 2 (its default; the samples ran on copies)
    np.testing.assert_allclose(m.da.values, 4.0 * x, rtol=1e-9)
    p = m.res.probability_below(10.0).values
    z = (10.0 - m.res.mean.values) / m.res.sd.values
    np.testing.assert_allclose(p[~np.isnan(x)], stats.norm.cdf(z)[~np.isnan(x)])
    assert np.isnan(p[1, 1])


def test_dry_passes_write_nothing(tmp_path):
    _run(tmp_path, n=3)
    # the samples write OUT/<s>/y_000t.tif and y.csv; the FOSM passes (7 runs) add no file
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir() and p.name.isdigit()) == [
        "1",
        "2",
        "3",
    ]
    assert not (tmp_path / "0").exists()
    assert not list(tmp_path.glob("y_0*.tif")) and not (tmp_path / "y.csv").exists()
    assert (tmp_path / "p_below.tif").exists() and (tmp_path / "1" / "y.csv").exists()


def test_evaluate_errors(tmp_path):
    m = Growth()
    DynamicFramework(m, 2, out=tmp_path, quiet=True)
    y = evaluate(m, "y", {"a": 3.0})
    assert y.values[0, 1] == pytest.approx(9 * 2 + 2)
    with pytest.raises(FrameworkError, match="collected no 'z'"):
        evaluate(m, "z")
    with pytest.raises(FrameworkError, match="'c' is not a declared parameter"):
        evaluate(m, "y", {"c": 1.0})
    with pytest.raises(FrameworkError, match="samples.csv"):
        fosm(m, "y")
    assert not list(tmp_path.iterdir())
