"""``linkadapt evidence actors|tables|pack|unpack|replay|size``: the compact evidence store.

Git keeps, per study, what a replay needs (actor files, trial.json, one compressed table per
trial file); ``pack`` puts the full models into one archive per plan outside git, ``unpack``
brings them back checked, and ``replay`` rewrites trial folders from actors and seeds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._args import EVIDENCE_STORAGE, eta_printer, storage_arg


def _kb(paths: list[Path]) -> str:
    return f"{sum(p.stat().st_size for p in paths) / 1024:.0f} KB"


def _report_writes(done: object, what: str, kept_size: bool) -> int:
    """The one summary ``actors`` and ``tables`` print: written, kept, skipped."""
    kept = f" ({_kb(done.kept)})" if kept_size else ""  # type: ignore[attr-defined]
    print(f"{len(done.written)} {what} written ({_kb(done.written)}), "  # type: ignore[attr-defined]
          f"{len(done.kept)} kept as they were{kept}")  # type: ignore[attr-defined]
    for s in done.skipped:  # type: ignore[attr-defined]
        print(f"  nothing to write for {s}")
    return 0


def cmd_actors(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence._store_actors import write_actors

    return _report_writes(write_actors(a.storage, a.results, a.plan, tuple(a.study or ()),
                                       eta_printer()), "actor file(s)", kept_size=False)


def cmd_tables(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence._store_tables import write_tables

    return _report_writes(write_tables(a.storage, a.results, a.plan, tuple(a.study or ()),
                                       eta_printer()), "study table(s)", kept_size=True)


def cmd_pack(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence._store_pack import pack_plan

    p = pack_plan(a.storage, a.results, a.plan, a.out, tuple(a.study or ()), eta_printer())
    print(f"{p.sha256}  {p.path}")
    print(f"{p.files} files ({p.bytes_in / 2**20:.1f} MB) packed into {p.path} "
          f"({p.path.stat().st_size / 2**20:.1f} MB); its SHA-256 is in {p.sha_file} "
          "(commit that file)")
    return 0


def cmd_unpack(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence._store_pack import unpack_archive

    u = unpack_archive(a.archive, a.results, a.storage, a.sha256)
    print(f"{u.placed} file(s) placed under {a.results}, {u.kept} there already; "
          f"{u.checked_by_storage} checked against the storage's hashes, "
          f"{u.checked_by_manifest} against the archive's manifest alone")
    return 0


def cmd_replay(a: argparse.Namespace) -> int:
    from linkadapt.study.evidence._store_replay import TIMINGS, replay_trials

    done = replay_trials(a.storage, a.results, a.plan, tuple(a.study or ()), eta_printer(),
                         tuple(a.trial or ()))
    print(f"{done.trials} trial(s) replayed: {done.placed} file(s) placed, each equal to the "
          f"file its trial stored (the timings {', '.join(TIMINGS)} are the stored ones)")
    for line in done.problems:
        print(f"  not placed: {line}", file=sys.stderr)
    return 1 if done.problems else 0


def cmd_size(a: argparse.Namespace) -> int:
    from linkadapt.study.core import LinkadaptError
    from linkadapt.study.evidence._store_size import size_lines, store_size

    if not Path(a.results).is_dir():
        raise LinkadaptError(f"--results {a.results} is not a folder")
    print("\n".join(size_lines(store_size(a.results, eta_printer()))))
    return 0


def _selection(p: argparse.ArgumentParser) -> None:
    storage_arg(p, EVIDENCE_STORAGE, "storage of the studies")
    p.add_argument("--results", default="results/evidence",
                   help="their artifact root: the study folders (default: %(default)s)")
    p.add_argument("--plan", default=None, metavar="NAME|FILE.toml",
                   help="the plan whose studies to take (default: every study of the storage)")
    p.add_argument("--study", action="append", metavar="PATTERN",
                   help="only studies whose name matches this shell pattern (repeatable)")


def add_store_commands(ev: argparse.ArgumentParser, parser_class: type) -> None:
    """The store's commands, as subcommands of ``linkadapt evidence``."""
    sub = ev.add_subparsers(dest="store", metavar="{actors,tables,pack,unpack,replay,size}",
                            parser_class=parser_class,
                            help="a command of the compact evidence store (below); without "
                                 "one, the plan's studies are trained")
    ac = sub.add_parser("actors", help="write the actor file beside each model (idempotent)")
    _selection(ac)
    ac.set_defaults(func=cmd_actors)
    tb = sub.add_parser("tables", help="one compressed table per study and trial file")
    _selection(tb)
    tb.set_defaults(func=cmd_tables)
    pk = sub.add_parser("pack", help="a plan's full models into one .tar.xz outside git")
    _selection(pk)
    pk.add_argument("--out", required=True, metavar="FILE.tar.xz", help="the archive")
    pk.set_defaults(func=cmd_pack)
    up = sub.add_parser("unpack", help="an archive of `pack`, checked, into the study folders")
    up.add_argument("archive", metavar="FILE.tar.xz", help="an archive that `pack` wrote")
    up.add_argument("--results", default="results/evidence", help="the artifact root to "
                    "unpack into (default: %(default)s)")
    up.add_argument("--storage", default=None, help="storage whose hashes the files are "
                    "checked against (default: the one the archive was packed from)")
    up.add_argument("--sha256", default=None, metavar="HEX",
                    help="the archive's SHA-256 (default: its FILE.tar.xz.sha256 beside it)")
    up.set_defaults(func=cmd_unpack)
    rp = sub.add_parser("replay", help="rewrite trial folders from their actors and seeds")
    _selection(rp)
    rp.add_argument("--trial", action="append", type=int, metavar="N",
                    help="only trial N of each study (repeatable; default: every complete one)")
    rp.set_defaults(func=cmd_replay)
    sz = sub.add_parser("size", help="dry run: files and bytes the compact store of a results "
                        "folder keeps in git, and what leaves it (nothing is changed)")
    sz.add_argument("--results", default="results/evidence", help="the artifact root "
                    "(default: %(default)s)")
    sz.set_defaults(func=cmd_size)
