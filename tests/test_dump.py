"""LIGGGHTS/LAMMPS dump reader: column order, boxes, multiple snapshots, and bad input."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from maplang.analysis.dump import (
    DumpFormatError,
    MissingColumnError,
    expand_dump_paths,
    read_dump,
    read_dumps,
)

COLS = ["id", "type", "x", "y", "z", "vx", "vy", "vz", "radius", "c_cn"]


def dump_text(step, data: dict, order, box=((0, 1), (0, 2), (0, 3)), flags="ff pp ff", tilt=None):
    n = len(data["id"])
    lines = ["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(n)]
    if tilt is None:
        lines.append(f"ITEM: BOX BOUNDS {flags}")
        lines += [f"{lo} {hi}" for lo, hi in box]
    else:
        lines.append(f"ITEM: BOX BOUNDS xy xz yz {flags}")
        lines += [f"{lo} {hi} {t}" for (lo, hi), t in zip(box, tilt, strict=True)]
    lines.append("ITEM: ATOMS " + " ".join(order))
    for i in range(n):
        fmt = [
            str(int(data[c][i])) if c in ("id", "type") else repr(float(data[c][i])) for c in order
        ]
        lines.append(" ".join(fmt))
    return "\n".join(lines) + "\n"


def random_data(rng, n=7):
    data = {c: rng.uniform(0, 1, n) for c in COLS}
    data["id"] = rng.permutation(np.arange(1, n + 1) * 3)
    data["type"] = rng.integers(1, 4, n)
    data["c_cn"] = rng.integers(0, 8, n).astype(float)
    return data


@pytest.mark.parametrize(
    "order", list(itertools.islice(itertools.permutations(COLS), 0, None, 400000))[:8]
)
def test_any_column_order_and_sorted_by_id(tmp_path, rng, order):
    data = random_data(rng)
    p = tmp_path / "d.txt"
    p.write_text(dump_text(5, data, order))
    (s,) = read_dump(p)
    idx = np.argsort(data["id"])
    assert s.timestep == 5 and s.natoms == 7
    np.testing.assert_array_equal(s["id"], data["id"][idx])
    assert s["type"].dtype == np.int64
    pos = s.positions()
    np.testing.assert_array_equal(pos, np.column_stack([data[c][idx] for c in "xyz"]))
    np.testing.assert_array_equal(s.radius(), data["radius"][idx])
    np.testing.assert_array_equal(s["c_cn"], data["c_cn"][idx])


def test_shuffled_orders_give_identical_snapshots(tmp_path, rng):
    data = random_data(rng, 11)
    orders = [COLS, COLS[::-1], [COLS[i] for i in rng.permutation(len(COLS))]]
    snaps = []
    for k, o in enumerate(orders):
        p = tmp_path / f"d{k}.txt"
        p.write_text(dump_text(1, data, o))
        snaps.append(read_dump(p)[0])
    for s in snaps[1:]:
        for c in COLS:
            np.testing.assert_array_equal(s[c], snaps[0][c])


def test_periodic_flags_box_and_scaled_coordinates(tmp_path, rng):
    data = random_data(rng)
    data["xs"], data["ys"], data["zs"] = data.pop("x"), data.pop("y"), data.pop("z")
    order = ["id", "type", "xs", "ys", "zs", "radius"]
    box = ((-1.0, 3.0), (0.0, 0.5), (2.0, 4.0))
    p = tmp_path / "d.txt"
    p.write_text(dump_text(0, data, order, box=box, flags="pp fm ff"))
    (s,) = read_dump(p)
    assert s.boundary == ("pp", "fm", "ff")
    assert s.periodic == (True, False, False)
    np.testing.assert_array_equal(s.box_lo, [-1.0, 0.0, 2.0])
    np.testing.assert_array_equal(s.box_length, [4.0, 0.5, 2.0])
    idx = np.argsort(data["id"])
    np.testing.assert_allclose(s.positions()[:, 0], -1.0 + 4.0 * data["xs"][idx])
    np.testing.assert_allclose(s.positions()[:, 2], 2.0 + 2.0 * data["zs"][idx])


def test_triclinic_header(tmp_path, rng):
    data = random_data(rng)
    p = tmp_path / "d.txt"
    p.write_text(dump_text(3, data, COLS, tilt=(0.1, 0.0, -0.2), flags="pp pp ff"))
    (s,) = read_dump(p)
    assert s.tilt == (0.1, 0.0, -0.2)
    assert s.periodic == (True, True, False)


def test_multiple_snapshots_and_glob_sorted_by_timestep(tmp_path, rng):
    d1, d2, d3 = random_data(rng), random_data(rng), random_data(rng)
    (tmp_path / "dump_b.txt").write_text(dump_text(200, d2, COLS) + "\n" + dump_text(300, d3, COLS))
    (tmp_path / "dump_a.txt").write_text(dump_text(100, d1, COLS))
    assert [s.timestep for s in read_dump(tmp_path / "dump_b.txt")] == [200, 300]
    snaps = read_dumps(str(tmp_path / "dump_*.txt"))
    assert [s.timestep for s in snaps] == [100, 200, 300]
    assert snaps[0].path.name == "dump_a.txt"


def test_duplicate_timestep_across_files(tmp_path, rng):
    d = random_data(rng)
    (tmp_path / "dump_1.txt").write_text(dump_text(7, d, COLS))
    (tmp_path / "dump_2.txt").write_text(dump_text(7, d, COLS))
    with pytest.raises(DumpFormatError, match="timestep 7 also appears"):
        read_dumps(str(tmp_path / "dump_*.txt"))


def test_no_match_and_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no file matches"):
        expand_dump_paths(str(tmp_path / "nothing_*.txt"))
    with pytest.raises(FileNotFoundError, match="no such file"):
        expand_dump_paths(tmp_path / "absent.txt")


# -- bad input: file and line named -------------------------------------------------------
def _write(tmp_path, text):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    return p


def test_truncated_atom_block_names_file_and_line(tmp_path, rng):
    text = dump_text(10, random_data(rng, 5), COLS)
    lines = text.splitlines()[:-2]  # drop two atom lines
    p = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(DumpFormatError, match=r"bad\.txt, line 12: truncated atom block") as e:
        read_dump(p)
    assert e.value.line == 12 and e.value.path == p


def test_truncated_header(tmp_path, rng):
    text = dump_text(10, random_data(rng, 5), COLS)
    p = _write(tmp_path, "\n".join(text.splitlines()[:6]) + "\n")
    with pytest.raises(DumpFormatError, match="line 7: file ends inside BOX BOUNDS"):
        read_dump(p)


def test_row_with_wrong_field_count(tmp_path, rng):
    lines = dump_text(10, random_data(rng, 5), COLS).splitlines()
    lines[11] = lines[11] + " 9.0"  # third atom line (line 12) gets an extra field
    p = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(DumpFormatError, match="line 12: atom line has 11 fields, the header"):
        read_dump(p)


def test_non_numeric_field(tmp_path, rng):
    lines = dump_text(10, random_data(rng, 5), COLS).splitlines()
    parts = lines[13].split()
    parts[4] = "abc"
    lines[13] = " ".join(parts)
    p = _write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(DumpFormatError, match="line 14: non-numeric value"):
        read_dump(p)


def test_bad_items(tmp_path, rng):
    good = dump_text(10, random_data(rng, 3), COLS).splitlines()
    bad = list(good)
    bad[1] = "ten"
    with pytest.raises(DumpFormatError, match="line 2: timestep must be an integer"):
        read_dump(_write(tmp_path, "\n".join(bad)))
    bad = list(good)
    bad[2] = "ITEM: NUMBER OF GRAINS"
    with pytest.raises(DumpFormatError, match="line 3: expected 'ITEM: NUMBER OF ATOMS'"):
        read_dump(_write(tmp_path, "\n".join(bad)))
    bad = list(good)
    bad[8] = "ITEM: ATOMS id type x x"
    with pytest.raises(DumpFormatError, match="line 9: duplicate column name"):
        read_dump(_write(tmp_path, "\n".join(bad)))
    bad = list(good)
    bad[6] = "0 two"
    with pytest.raises(DumpFormatError, match="line 7: non-numeric box bound"):
        read_dump(_write(tmp_path, "\n".join(bad)))
    with pytest.raises(DumpFormatError, match="empty file"):
        read_dump(_write(tmp_path, "\n\n"))
    with pytest.raises(DumpFormatError, match="cannot read dump file"):
        read_dump(tmp_path / "absent.txt")


def test_empty_timestep(tmp_path):
    text = "ITEM: TIMESTEP\n5\nITEM: NUMBER OF ATOMS\n0\nITEM: BOX BOUNDS ff ff ff\n0 1\n0 1\n0 1\n"
    text += "ITEM: ATOMS id type x y z\n"
    p = _write(tmp_path, text)
    with pytest.raises(DumpFormatError, match=r"line 1: empty timestep 5 \(0 atoms\)"):
        read_dump(p)
    (s,) = read_dump(p, allow_empty=True)
    assert s.natoms == 0


def test_missing_columns_named(tmp_path, rng):
    data = random_data(rng)
    p = _write(tmp_path, dump_text(42, data, ["id", "type", "x", "y", "z"]))
    (s,) = read_dump(p)
    with pytest.raises(MissingColumnError, match=r"bad\.txt \(timestep 42, line 1\).*'radius'"):
        s["radius"]
    with pytest.raises(MissingColumnError, match="no velocity columns"):
        s.velocities()
    with pytest.raises(MissingColumnError, match="missing column"):
        s.require("vx", "c_cn")


def test_duplicate_ids(tmp_path, rng):
    data = random_data(rng, 4)
    data["id"][1] = data["id"][0]
    with pytest.raises(DumpFormatError, match="duplicate atom ids"):
        read_dump(_write(tmp_path, dump_text(1, data, COLS)))
