"""Run the LIGGGHTS column-collapse decks serially (one core, ``nice -n 19``).

Writes each deck with :mod:`liggghts_decks` into ``OUT/<case>/in.collapse``, runs
``liggghts -in in.collapse`` there (dumps ``dump_*.txt``, log ``log.txt``), and records
``run.json`` (wall time, grains, steps, whether the rest criterion was met). A case whose
``run.json`` exists is skipped unless ``--force``. Usage::

    python scripts/run_column_collapse.py out/column_collapse            # all eight
    python scripts/run_column_collapse.py out/cc --case a0.88_rigid      # one
    python scripts/run_column_collapse.py out/cc --smooth --case a0.88_smooth

The binary is ``liggghts`` (Debian package ``liggghts``), or ``$LIGGGHTS``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import time
from pathlib import Path

from liggghts_decks import ASPECT_RATIOS, CollapseCase, all_cases, write_deck


def liggghts_binary() -> str:
    exe = os.environ.get("LIGGGHTS") or shutil.which("liggghts") or shutil.which("lmp_serial")
    if not exe:
        raise SystemExit("liggghts not found: apt-get install liggghts, or set $LIGGGHTS")
    return exe


def run_case(case: CollapseCase, outdir: Path, force: bool = False, nice: int = 19) -> dict:
    deck = write_deck(case, outdir)
    rundir = deck.parent
    record = rundir / "run.json"
    if record.exists() and not force:
        print(f"{case.name}: done before ({record}), skipped")
        return json.loads(record.read_text())
    for old in rundir.glob("dump_*.txt"):
        old.unlink()
    cmd = ["nice", "-n", str(nice), liggghts_binary(), "-in", deck.name]
    t0 = time.perf_counter()
    with open(rundir / "log.txt", "w") as log:
        proc = subprocess.run(cmd, cwd=rundir, stdout=log, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    text = (rundir / "log.txt").read_text(errors="replace")
    if proc.returncode != 0 or "COLLAPSE_DONE" not in text:
        errs = [ln for ln in text.splitlines() if "ERROR" in ln]
        raise SystemExit(
            f"{case.name}: liggghts failed (rc {proc.returncode}) in {rundir}: "
            f"{errs[-1] if errs else 'no ERROR line; see log.txt'}"
        )
    m = re.search(r"COLLAPSE_DONE step (\d+) ekin (\S+) threshold (\S+)", text)
    step, ekin, thr = int(m.group(1)), float(m.group(2)), float(m.group(3))
    grains = [int(g) for g in re.findall(r"(\d+) atoms in group mobile", text)]
    info = dict(
        case=case.name,
        aspect_ratio=case.aspect_ratio,
        bed="smooth" if case.smooth else case.bed,
        d=case.d,
        L_i=case.L_i,
        H_i_nominal=case.H_i,
        z_floor=case.z_floor,
        width=case.width,
        length=case.length,
        dt=case.dt,
        mobile_grains=grains[-1] if grains else None,
        final_step=step,
        T_final=step * case.dt / (case.H_i / 9.81) ** 0.5,
        ekin_final=ekin,
        ekin_threshold=thr,
        at_rest=ekin < thr,
        wall_s=round(wall, 1),
        dumps=len(list(rundir.glob("dump_*.txt"))),
    )
    record.write_text(json.dumps(info, indent=2))
    print(
        f"{case.name}: {info['mobile_grains']} grains, T_final {info['T_final']:.2f}, "
        f"at rest {info['at_rest']}, {wall:.0f} s"
    )
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--case", action="append", help="case name(s); default all eight")
    ap.add_argument("--smooth", action="store_true", help="frictionless smooth rigid floor cases")
    ap.add_argument("--force", action="store_true", help="rerun cases that have run.json")
    args = ap.parse_args(argv)
    if args.smooth:
        cases = [CollapseCase(a, "rigid", smooth=True) for a in ASPECT_RATIOS]
    else:
        # cheapest first, so partial results arrive early
        cases = sorted(all_cases(), key=lambda c: (c.aspect_ratio, c.bed))
    if args.case:
        cases = [c for c in cases if c.name in args.case]
        if not cases:
            ap.error(f"no case named {args.case}")
    for c in cases:
        run_case(c, args.outdir, force=args.force)


if __name__ == "__main__":
    main()
