"""``discoforcing data``: the dance corpus (synthesize, import, check, draw, demo set)."""
from __future__ import annotations

import argparse
import json

from discoforcing.commands._util import emit


def register(subparsers) -> None:
    p = subparsers.add_parser("data", help="make, import and check dance corpora")
    sub = p.add_subparsers(dest="data_command", required=True)

    s = sub.add_parser("synth", help="synthesize a corpus: music + choreographed dancers")
    s.add_argument("--out", required=True)
    s.add_argument("--minutes", type=float, required=True, help="minutes of motion to make")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--jobs", type=int, default=1)
    s.add_argument("--dancers", type=int, default=1, help="dancers per track")
    s.add_argument("--moves", default=None,
                   help="a folder of real dance (G1 Moves after `data import-g1moves`): the dancers dance moves cut from "
                        "its train takes; without it, the procedural move library")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_synth)

    for name, fn in (("import-aist", "import_aist"), ("import-finedance", "import_finedance")):
        i = sub.add_parser(name, help=f"import {name.split('-')[1].upper()} into the corpus format")
        i.add_argument("--src", required=True)
        i.add_argument("--out", required=True)
        i.add_argument("--json", action="store_true")
        i.set_defaults(func=_importer(fn))

    # --- G1 Moves: real human dance, already on the G1 (robot/g1moves.py) ----------------
    g = sub.add_parser("import-g1moves", help="import G1 Moves (real human dance on the G1, CC BY 4.0): the 50 Hz "
                                               "robot reference and the SMPL body, from a folder you give")
    g.add_argument("--src", required=True, help="the G1 Moves folder (its CSVs anywhere below it)")
    g.add_argument("--out", required=True, help="corpus folder to write (index.json, motion/, robot/)")
    g.add_argument("--height", type=float, default=None, help="body height in metres (default: the neutral body)")
    g.add_argument("--max-clips", type=int, default=None, help="import only the first N files (sorted by name)")
    g.add_argument("--json", action="store_true")
    g.set_defaults(func=_import_g1moves)

    r = sub.add_parser("report", help="quality checks of a corpus (beats, BAS, stillness, feet)")
    r.add_argument("--data", required=True)
    r.add_argument("--max-clips", type=int, default=None)
    r.add_argument("--beat-tracks", type=int, default=None, help="beat-track at most this many audio files")
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=_report)

    h = sub.add_parser("sheet", help="contact sheets (PNG) of poses over a few beats, one per style")
    h.add_argument("--data", required=True)
    h.add_argument("--out", required=True)
    h.add_argument("--beats", type=int, default=8)
    h.add_argument("--json", action="store_true")
    h.set_defaults(func=_sheet)

    d = sub.add_parser("demo", help="regenerate the demo tracks (assets/demo)")
    d.add_argument("--out", default="assets/demo")
    d.add_argument("--format", choices=("ogg", "wav"), default="ogg")
    d.add_argument("--json", action="store_true")
    d.set_defaults(func=_demo)

    # recorded music: Debian game-music packages and a user's own files
    fm = sub.add_parser("fetch-music", help="fetch freely licensed game music (Debian packages: GPL, CC BY-SA, BSD-like; apt-get download)")
    fm.add_argument("--cache", default=None, help="where the packages go (default ~/.cache/discoforcing/music, "
                                                   "or $DISCOFORCING_MUSIC_CACHE)")
    fm.add_argument("--packages", default=None, help="comma-separated package names (default: all known)")
    fm.add_argument("--update", action="store_true", help="run apt-get update first (root only)")
    fm.add_argument("--json", action="store_true")
    fm.set_defaults(func=_fetch_music)

    im = sub.add_parser("import-music", help="recorded songs -> corpus clips (offline beats, sections; the choreographer dances)")
    im.add_argument("--src", nargs="+", required=True, help="audio files and folders (a fetch-music cache, a music collection)")
    im.add_argument("--out", required=True, help="corpus directory to write (or, with --append, to add to)")
    im.add_argument("--append", action="store_true", help="add the clips to an existing corpus")
    im.add_argument("--test-packages", default=None,
                    help="comma-separated packages held out as the test split (default: every package of the "
                         "validation and test splits, core.data.songs.HELD_OUT_PACKAGES; '' for none)")
    im.add_argument("--test-split", default="test", help="split name of the held-out songs (default test)")
    im.add_argument("--licence", default=None, help="licence of your own files (recorded per clip)")
    im.add_argument("--seed", type=int, default=0)
    im.add_argument("--jobs", type=int, default=1)
    im.add_argument("--max-songs", type=int, default=None)
    im.add_argument("--max-seconds", type=float, default=120.0,
                    help="a longer song gives its middle this many seconds (0: whole songs; default 120)")
    im.add_argument("--min-seconds", type=float, default=20.0,
                    help="shorter audio files are sound effects, not songs, and are left out (default 20)")
    im.add_argument("--dance-beats", choices=("offline", "tracker", "steady"), default="offline",
                    help="beats the dance is laid on: librosa's offline ones (default), the causal beat tracker's "
                         "as the live stream hears them, or steady: the tracker's on a steady grid")
    im.add_argument("--json", action="store_true")
    im.set_defaults(func=_import_music)

    c = sub.add_parser("choreograph", help="dance to a real audio file (librosa analysis)")
    c.add_argument("--audio", required=True)
    c.add_argument("--out", required=True)
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_choreograph)


def _synth(args: argparse.Namespace) -> int:
    from core.data.corpus import synth_corpus

    emit(synth_corpus(args.out, args.minutes, args.seed, jobs=args.jobs, dancers=args.dancers, moves=args.moves), args.json)
    return 0


def _importer(fn_name: str):
    def run(args: argparse.Namespace) -> int:
        from core.data import importers  # written by the importers' owner

        emit(getattr(importers, fn_name)(args.src, args.out), args.json)
        return 0

    return run


def _import_g1moves(args: argparse.Namespace) -> int:
    from robot.g1moves import import_g1moves

    rep = import_g1moves(args.src, args.out, height=args.height, max_clips=args.max_clips)
    emit(rep, args.json)
    return 0 if rep["clips"] > 0 else 1


def _report(args: argparse.Namespace) -> int:
    from core.data.quality import quality_report

    rep = quality_report(args.data, max_clips=args.max_clips, beat_tracks=args.beat_tracks)
    if args.json:
        emit(rep, True)
    else:
        print(json.dumps(rep, indent=1))
    return 0


def _sheet(args: argparse.Namespace) -> int:
    from core.data.sheet import corpus_sheets

    emit(corpus_sheets(args.data, args.out, n_beats=args.beats), args.json)
    return 0


def _demo(args: argparse.Namespace) -> int:
    from core.data.corpus import make_demo_set

    emit(make_demo_set(args.out, fmt=args.format), args.json)
    return 0


def _choreograph(args: argparse.Namespace) -> int:
    from core.data.music_import import choreograph_file

    rep = choreograph_file(args.audio, args.out, seed=args.seed)
    rep.pop("choreography", None)
    emit(rep, args.json)
    return 0 if rep["status"] == "ok" else 1


def _fetch_music(args: argparse.Namespace) -> int:
    from core.data.songs import DEFAULT_CACHE, PACKAGES, fetch_packages

    names = tuple(n.strip() for n in args.packages.split(",") if n.strip()) if args.packages else tuple(PACKAGES)
    emit(fetch_packages(names, args.cache or DEFAULT_CACHE, update=args.update), args.json)
    return 0


def _import_music(args: argparse.Namespace) -> int:
    from core.data.music_import import import_music
    from core.data.songs import TEST_PACKAGES
    from core.eval.recorded import tracker_lag

    test = TEST_PACKAGES if args.test_packages is None else tuple(
        n.strip() for n in args.test_packages.split(",") if n.strip())
    rep = import_music(args.src, args.out, test_packages=test, seed=args.seed, jobs=args.jobs, append=args.append,
                       test_split=args.test_split, licence=args.licence, max_songs=args.max_songs,
                       max_seconds=args.max_seconds or None, min_seconds=args.min_seconds,
                       dance_beats=args.dance_beats, lag=None if args.dance_beats == "offline" else tracker_lag())
    if args.json:
        emit(rep, True)
    else:
        print(json.dumps(rep, indent=1))
    return 0
