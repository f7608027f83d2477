"""Parameter kinds: MapOrNumber, Points, List[...], Path — parsing, grid checks, --help, runs."""

from __future__ import annotations

import numpy as np
import pytest

from maplang import (
    Field,
    List,
    MapOrNumber,
    NumberOr,
    Parameter,
    ParameterError,
    Points,
    StaticModel,
)
from maplang.__main__ import main, parameter_help
from maplang.errors import InputError
from maplang.framework import Path
from maplang.framework.runner import RunOptions, load_case, prepare, run_model
from maplang.grid import Grid, GridMismatchError
from maplang.io import readmap, report
from tests.conftest import make_grid


class Kinds(StaticModel):
    """Model with one parameter of each kind."""

    depth = MapOrNumber(2.0, unit="m", range=(0.0, None), keywords=("catani",), help="depth")
    wt = MapOrNumber("", unit="m", help="water table (optional)")
    gauges = Points("", help="gauges")
    bounds = List[float]((50.0, 100.0), unit="mm/day", range=(0.0, None), help="class bounds")
    names = List[str](("a",), min_items=1, help="labels")
    table = Path("", help="a table")
    z0 = NumberOr("auto", unit="m", range=(0.0, None), keywords=("none",), help="floor")

    def initial(self):
        pass


def test_map_or_number_values():
    m = Kinds()
    assert m.depth == 2.0 and m.wt == ""
    m.depth = "3"
    assert m.depth == 3.0
    m.depth = "catani"
    assert m.depth == "catani"
    with pytest.raises(ParameterError, match=r"'depth'.*outside the allowed range \[0, inf\) m"):
        m.depth = -1
    with pytest.raises(ParameterError, match="'depth'.*raster path or a number"):
        m.depth = ""
    with pytest.raises(ParameterError, match="'depth'"):
        m.depth = [1, 2]


def test_map_or_number_reads_a_field_either_way(tmp_path):
    g = make_grid((3, 4), cellsize=10.0)
    like = Field.full(0.0, g)
    m = Kinds()
    f = m.readparameter("depth", like)
    assert f.shape == (3, 4) and np.all(f.values == 2.0)
    r = Field.from_numpy(np.arange(12.0).reshape(3, 4) + 1.0, like=g)
    report(r, tmp_path / "d.tif")
    m.depth = str(tmp_path / "d.tif")
    np.testing.assert_array_equal(m.readparameter("depth", like).values, r.values)
    report(Field.from_numpy(r.values - 5.0, like=g), tmp_path / "neg.tif")
    m.depth = str(tmp_path / "neg.tif")
    with pytest.raises(ParameterError, match=r"'depth'.*neg.tif \(minimum -4\)"):
        m.readparameter("depth", like)
    m.depth = str(tmp_path / "missing.tif")
    with pytest.raises(ParameterError, match="'depth'.*no such file"):
        m.readparameter("depth", like)
    assert m.readparameter("wt", like) is None
    m.depth = "catani"
    assert m.readparameter("depth", like) is None
    other = Field.full(1.0, make_grid((5, 5), cellsize=10.0))
    report(other, tmp_path / "other.tif")
    m.depth = str(tmp_path / "other.tif")
    with pytest.raises((InputError, GridMismatchError), match="parameter 'depth'"):
        m.readparameter("depth", like)


def test_points_forms_and_grid_check():
    m = Kinds()
    assert m.gauges == ()
    m.gauges = "D:15:25; R:5:5"
    assert m.gauges == (("D", 15.0, 25.0), ("R", 5.0, 5.0))
    m.gauges = "15:25;5:5"
    assert m.gauges == (("1", 15.0, 25.0), ("2", 5.0, 5.0))
    m.gauges = {"D": [15, 25]}
    assert m.gauges == (("D", 15.0, 25.0),)
    m.gauges = [[1, 2], ["X", 3, 4]]
    assert m.gauges == (("1", 1.0, 2.0), ("X", 3.0, 4.0))
    for bad, match in (
        ("D:1:2:3", "name:x:y"),
        ("D:1", "numbers"),
        ("D:a:2", "numbers"),
        ("D:1:2;D:3:4", "unique"),
    ):
        with pytest.raises(ParameterError, match=f"'gauges'.*{match}"):
            m.gauges = bad
    g = Grid.from_origin(0.0, 30.0, 10.0, (3, 4))  # x 0..40, y 0..30
    m.gauges = "D:15:25;R:39:1"
    assert m.readparameter("gauges", Field.full(0.0, g)) == m.gauges
    m.gauges = "D:15:25;R:45:5"
    with pytest.raises(ParameterError, match=r"point 'R' \(45, 5\) lies outside the grid"):
        m.readparameter("gauges", Field.full(0.0, g))


def test_lists():
    m = Kinds()
    assert m.bounds == (50.0, 100.0)
    m.bounds = "10,20.5, 40"
    assert m.bounds == (10.0, 20.5, 40.0)
    m.bounds = [1, 2]
    assert m.bounds == (1.0, 2.0)
    with pytest.raises(ParameterError, match=r"'bounds\[\]'.*-1.0 is outside"):
        m.bounds = "1,-1"
    with pytest.raises(ParameterError, match="'bounds\\[\\]'.*expected a number, got 'x'"):
        m.bounds = "1,x"
    m.names = "p, q"
    assert m.names == ("p", "q")
    with pytest.raises(ParameterError, match="'names'.*at least 1"):
        m.names = ""
    with pytest.raises(TypeError):
        List[dict]


def test_number_or_keyword():
    m = Kinds()
    assert m.z0 == "auto"
    m.z0 = "0.25"
    assert m.z0 == 0.25
    m.z0 = 3
    assert m.z0 == 3.0 and isinstance(m.z0, float)
    m.z0 = " NONE "
    assert m.z0 == "none"
    m.z0 = "Auto"
    assert m.z0 == "auto"
    for bad, match in (
        ("floor", r"expected a number \(m\) or 'auto' or 'none', got 'floor'"),
        ("", "expected a number"),
        ("-1", r"-1.0 is outside the allowed range \[0, inf\) m"),
        ("nan", "nan is not a finite number"),
        (True, "expected a number"),
        ([1.0], "expected a number"),
    ):
        with pytest.raises(ParameterError, match=f"parameter 'z0' \\(assignment\\): {match}"):
            m.z0 = bad
    assert m.z0 == "auto"  # a failed assignment keeps the value
    with pytest.raises(TypeError, match="keyword"):
        NumberOr(1.0)  # a number default needs keywords=
    with pytest.raises(TypeError):
        NumberOr("auto", choices=("auto",))
    assert NumberOr(1.0, keywords=("auto",)).default == 1.0


def test_path_exists_checks(tmp_path):
    m = Kinds()
    (tmp_path / "t.toml").write_text("")
    m.table = str(tmp_path / "t.toml")
    with pytest.raises(ParameterError, match="'table'.*no such file"):
        m.table = str(tmp_path / "nope.toml")
    with pytest.raises(ParameterError, match="no such file"):
        m.table = str(tmp_path)  # a folder is not a file


def test_declaration_errors():
    with pytest.raises(ParameterError):
        MapOrNumber(-1.0, range=(0.0, None))
    with pytest.raises(TypeError):
        Points("", range=(0, 1))
    with pytest.raises(TypeError):
        Path(3)


def test_help_shows_kinds_and_units():
    text = parameter_help(Kinds)
    line = {ln.split()[0]: ln for ln in text.splitlines()[4:]}
    assert "raster|number|catani in [0, inf)" in line["depth"] and " m " in line["depth"]
    assert "name:x:y;..." in line["gauges"]
    assert "list of number in [0, inf)" in line["bounds"] and "mm/day" in line["bounds"]
    assert "existing file" in line["table"]
    assert "number|auto|none in [0, inf)" in line["z0"] and " m " in line["z0"]


MODEL_FILE = """
from maplang import List, MapOrNumber, Points, StaticModel
from maplang.framework import Path


class K(StaticModel):
    depth = MapOrNumber(2.0, unit="m", range=(0.0, None), help="depth")
    gauges = Points("", help="gauges")
    bounds = List[float]((50.0,), help="bounds")
    table = Path("table.toml", help="a table")

    def initial(self):
        dem = self.readmap(self.dem_path)
        self.report(self.readparameter("depth", dem), "depth")
        self.readparameter("gauges", dem)

    dem_path = ""
"""


def test_case_file_and_set_through_the_runner(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "k.py").write_text(MODEL_FILE.replace('dem_path = ""', 'dem_path = "dem.tif"'))
    report(Field.full(1.0, Grid.from_origin(0.0, 2.0, 1.0, (2, 2))), tmp_path / "dem.tif")
    case = tmp_path / "case.toml"
    case.write_text("[parameters]\nbounds = [1.0, 2.5]\ngauges = { D = [0.5, 1.5] }\n")
    # the default table.toml does not exist: the run stops before initial() with the name
    with pytest.raises(ParameterError, match="'table' \\(default\\): no such file: table.toml"):
        run_model(tmp_path / "k.py", RunOptions(config=str(case), out="o", quiet=True))
    (tmp_path / "table.toml").write_text("")
    model, _, info = prepare(tmp_path / "k.py", RunOptions(config=str(case), set=["depth=4"]))
    assert model.bounds == (1.0, 2.5) and model.gauges == (("D", 0.5, 1.5),)
    assert info["parameters"]["depth"] == 4.0
    assert (
        run_model(
            tmp_path / "k.py", RunOptions(config=str(case), out="o", quiet=True, set=["depth=4"])
        )
        == 0
    )
    assert np.all(readmap(tmp_path / "o" / "depth.tif").values == 4.0)
    assert load_case(case).parameters["bounds"] == [1.0, 2.5]
    # a point off the grid is a clear exit-2 error from the command line
    rc = main(
        [
            str(tmp_path / "k.py"),
            "--config",
            str(case),
            "--set",
            "gauges=D:9:9",
            "--out",
            "o2",
            "--quiet",
        ]
    )
    assert rc == 2


def test_plain_parameter_default_still_typed():
    class P(StaticModel):
        a = Parameter(1.0)

    assert P().a == 1.0
