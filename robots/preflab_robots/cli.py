"""``preflab domains``, ``preflab robots build``, ``preflab clips prerender``, ``preflab inspect``.

Heavy libraries (MuJoCo, scikit-learn, viser) are imported inside the
handlers, so ``preflab --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def default_domains_dir() -> Path:
    """The server's default domains folder: ``domains`` in the data folder (``var/domains``
    in a checkout; see :func:`preflab.resources.data_home`)."""
    from preflab.resources import data_home

    return data_home() / "domains"


def default_clips_dir() -> Path:
    """The server's default clip cache: ``clips`` in the data folder (``var/clips``)."""
    from preflab.resources import data_home

    return data_home() / "clips"


ROBOT_DOMAIN_NAMES = ("jaco-handover", "blossom-gesture")


def add_domain_build(domains_sub: Any) -> None:
    """Add ``build`` to the ``preflab domains`` group (the group itself is the server's)."""
    from preflab_robots.representation import DEFAULT_SCALING, SCALINGS
    from preflab_robots.rq2 import DOMAINS as RQ2_DOMAINS

    dbuild = domains_sub.add_parser(
        "build",
        help="generate one domain's items and features and write <name>.npz",
        description="Build one domain file reproducibly from --seed: one of the paper's RQ2 "
        "domains (lunar-lander, driving, robot-face, robot-voice) or a robot (jaco-handover, "
        "blossom-gesture: the build of `preflab robots build`). A progress bar per stage goes "
        "to stderr, one summary line to stdout. See docs/rq2-domains.md.",
    )
    names = (*RQ2_DOMAINS, *ROBOT_DOMAIN_NAMES)
    dbuild.add_argument("name", choices=names, metavar="NAME", help=f"one of {', '.join(names)}")
    dbuild.add_argument("--seed", type=int, default=0, help="generator and training seed")
    dbuild.add_argument(
        "--n-items",
        type=int,
        default=None,
        help="items in the collection (default: 1000; JACO 1000, Blossom 1500)",
    )
    dbuild.add_argument(
        "--out",
        type=Path,
        default=default_domains_dir(),
        help=f"folder for the domain file (default {default_domains_dir()})",
    )
    dbuild.add_argument(
        "--jobs", type=int, default=1, help="worker processes, where a build can use them"
    )
    dbuild.add_argument(
        "--scaling",
        choices=SCALINGS,
        default=DEFAULT_SCALING,
        help=f"how features are put into the unit ball (default {DEFAULT_SCALING})",
    )
    dbuild.add_argument(
        "--stills",
        type=Path,
        default=None,
        help="also write PNG stills into this folder (robot-face, jaco-handover, blossom-gesture)",
    )
    dbuild.set_defaults(handler=_domains_build)


def add_domain_import(domains_sub: Any) -> None:
    """Add ``import`` to the ``preflab domains`` group: a lab's recordings or MuJoCo model."""
    from preflab_robots.representation import DEFAULT_SCALING, SCALINGS

    imp = domains_sub.add_parser(
        "import",
        help="import a lab's own recordings (--features, --media) or MuJoCo model "
        "(--trajectories, --mjcf, --joints) as a domain",
        description="Recordings: --features FILE --media DIR [--kind] [--ids FILE]; media are "
        "matched to items by file name <item_id>.<ext>. A MuJoCo model: --trajectories FILE "
        "--mjcf MODEL.xml --joints a,b,c --duration S [--camera ... | --camera-name NAME]. "
        "Every problem is listed at once and nothing is registered unless there is none. "
        "See docs/own-robot.md.",
    )
    imp.add_argument("name", help="the new domain's name (lower-case letters, digits, - _)")
    imp.add_argument("--features", type=Path, help="one row per item: .npy, .csv or .parquet")
    imp.add_argument("--media", type=Path, help="folder of <item_id>.<ext> media files")
    imp.add_argument("--kind", choices=("video", "image", "audio"), help="default: by extension")
    imp.add_argument("--ids", type=Path, help="item ids, one per line (default: row numbers)")
    imp.add_argument("--trajectories", type=Path, help=".npy (items, states, joints)")
    imp.add_argument("--mjcf", type=Path, help="the MuJoCo model's XML (its folder is copied)")
    imp.add_argument("--joints", help="comma-separated model joints, one per trajectory column")
    imp.add_argument("--duration", type=float, help="seconds each trajectory lasts (MuJoCo)")
    imp.add_argument(
        "--interpolation", choices=("linear", "cubic"), default="linear",
        help="how states are joined in clips (default linear)",
    )  # fmt: skip
    imp.add_argument("--camera", help="free camera x,y,z,distance,azimuth,elevation (MuJoCo)")
    imp.add_argument("--camera-name", help="a <camera> of the model (default: its first)")
    imp.add_argument(
        "--represent", choices=("pca", "autoencoder"),
        help="learn a --dim D representation from raw features (or trajectories)",
    )  # fmt: skip
    imp.add_argument("--dim", type=int, help="the representation's dimension")
    imp.add_argument(
        "--scaling", choices=SCALINGS, default=DEFAULT_SCALING,
        help="how features are put into the unit ball (default %(default)s)",
    )  # fmt: skip
    imp.add_argument("--seed", type=int, default=0, help="the representation's training seed")
    imp.add_argument("--description", default="", help="what researchers see about the domain")
    imp.add_argument("--replace", action="store_true", help="replace a domain of this name")
    imp.add_argument(
        "--out", type=Path, default=None,
        help=f"the domains folder (default $PREFLAB_DOMAINS_DIR or {default_domains_dir()})",
    )  # fmt: skip
    imp.set_defaults(handler=_domains_import)


def _domains_import(args: argparse.Namespace) -> int:
    import os

    from preflab_robots import importer

    out = args.out or Path(os.environ.get("PREFLAB_DOMAINS_DIR") or default_domains_dir())
    recordings = args.features is not None and args.media is not None
    model = args.trajectories is not None or args.mjcf is not None
    if recordings == model or (model and (args.trajectories is None or args.mjcf is None)):
        return _error(
            "give either --features FILE --media DIR (recordings) or --trajectories FILE "
            "--mjcf MODEL.xml --joints ... (a MuJoCo model)"
        )
    try:
        if recordings:
            done = importer.import_recordings(
                args.name, features=args.features, media=args.media, domains_dir=out,
                kind=args.kind, ids=args.ids, represent=args.represent, dim=args.dim,
                seed=args.seed, scaling=args.scaling, description=args.description,
                replace=args.replace,
            )  # fmt: skip
        else:
            if not args.joints:
                return _error("--joints names the model's joints, one per trajectory column")
            if args.duration is None:
                return _error("--duration gives the seconds each trajectory lasts")
            camera = importer.Camera.parse(args.camera) if args.camera else None
            represent = args.represent or (None if args.features else "pca")
            done = importer.import_mujoco(
                args.name, trajectories=args.trajectories, mjcf=args.mjcf,
                joints=[j.strip() for j in args.joints.split(",") if j.strip()],
                domains_dir=out, duration_s=args.duration, camera=camera,
                camera_name=args.camera_name, interpolation=args.interpolation,
                features=args.features, ids=args.ids, represent=represent,
                dim=args.dim if args.dim is not None else (None if args.features else 4),
                seed=args.seed, scaling=args.scaling, description=args.description,
                replace=args.replace,
            )  # fmt: skip
    except (importer.DomainImportError, ValueError) as error:
        return _error(str(error))
    meta = done.metadata
    print(
        f"{args.name}: {meta['n_items']} {meta['stimulus_kind']} items, "
        f"{meta['representation']['kind']} {meta['dim']}-D features -> {done.path} "
        f"(files in {done.media_dir}); restart the study server to register it"
    )
    return 0


def register(subparsers: Any) -> None:
    from preflab_robots.representation import DEFAULT_SCALING, SCALINGS

    robots_parser = subparsers.add_parser(
        "robots", help="build the robot domains (trajectory datasets and representations)"
    )
    robots_sub = robots_parser.add_subparsers(
        dest="robots_command", metavar="ACTION", required=True
    )
    build = robots_sub.add_parser(
        "build",
        help="generate trajectories, learn features and write <domain>.npz files",
        description="Generate the JACO handover and Blossom gesture trajectory datasets in "
        "MuJoCo, learn a low-dimensional representation of them, scale it into the unit ball "
        "and write one domain file per robot into --out. The same seed writes byte-identical "
        "files. See docs/robots.md.",
    )
    # The domains by the names every other command uses; jaco and blossom still work.
    domain_names = ("jaco-handover", "blossom-gesture")
    build.add_argument(
        "--domain",
        choices=(*domain_names, "all", "jaco", "blossom"),
        default="all",
        metavar="DOMAIN",
        help=f"{', '.join(domain_names)} or all (default)",
    )
    build.add_argument("--seed", type=int, default=0, help="generator and training seed")
    build.add_argument(
        "--n",
        type=int,
        default=None,
        help="trajectories per domain (default: the paper's 1000 JACO, 1500 Blossom)",
    )
    build.add_argument(
        "--out",
        type=Path,
        default=default_domains_dir(),
        help=f"folder for the domain files (default {default_domains_dir()})",
    )
    build.add_argument(
        "--representation",
        choices=("autoencoder", "pca"),
        default="autoencoder",
        help="how trajectories become features: an autoencoder's bottleneck, as in the paper, "
        "or PCA (default %(default)s)",
    )
    build.add_argument(
        "--scaling",
        choices=SCALINGS,
        default=DEFAULT_SCALING,
        help="how features are put into the unit ball (default %(default)s)",
    )
    build.add_argument(
        "--stills",
        type=Path,
        default=None,
        help="also write two PNG stills per domain into this folder",
    )
    build.set_defaults(handler=_build)

    clips = subparsers.add_parser("clips", help="manage the rendered video clips")
    clips_sub = clips.add_subparsers(dest="clips_command", metavar="ACTION", required=True)
    pre = clips_sub.add_parser(
        "prerender",
        help="render clips into the cache ahead of a study",
        description="Render a domain's trajectory clips (every variant, or one) into the clip "
        "cache, so that no participant waits for a render; clips already cached are skipped. "
        "A cached clip is keyed by everything that draws it, --size and --quality included: "
        "the study server serves 320x240 clips of the default quality.",
    )
    pre.add_argument(
        "--domain", required=True, help="a domain with rendered clips, e.g. jaco-handover"
    )
    pre.add_argument("--variant", default="all", help="one variant, or 'all' (default)")
    pre.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    pre.add_argument(
        "--ids", default=None, help="trajectory ids, e.g. '0-99,120' (default: every trajectory)"
    )
    pre.add_argument(
        "--quality",
        choices=("default", "high"),
        default="default",
        help="render quality; high adds shadows, 4x multisampling, finer tessellation and a "
        "slower x264 preset (default %(default)r)",
    )
    pre.add_argument("--size", default="320x240", help="WIDTHxHEIGHT (default 320x240)")
    pre.add_argument(
        "--domains-dir",
        type=Path,
        default=default_domains_dir(),
        help="folder of the domain files (default %(default)s)",
    )
    pre.add_argument(
        "--cache-dir",
        type=Path,
        default=default_clips_dir(),
        help="the clip cache, the study server's by default (default %(default)s)",
    )
    pre.set_defaults(handler=_prerender)

    inspect = subparsers.add_parser(
        "inspect",
        help="3-D inspector of a robot domain in the browser (viser)",
        description="Serve a viser page showing the domain's MuJoCo scene, a trajectory with a "
        "time slider, and a 3-D scatter of the items' features; with --study and "
        "--participant, also that participant's recorded queries, read from the study "
        "database. Runs until Ctrl-C. See docs/robots.md.",
    )
    inspect.add_argument(
        "domain", help="a domain with a MuJoCo scene: jaco-handover, blossom-gesture, an import"
    )
    inspect.add_argument(
        "--port",
        type=int,
        default=8080,
        help="port to listen on (default %(default)s, the dashboard's PREFLAB_INSPECTOR_URL)",
    )
    inspect.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default %(default)s)"
    )
    inspect.add_argument("--variant", default=None, help="scene variant (default: the first)")
    inspect.add_argument(
        "--domains-dir",
        type=Path,
        default=default_domains_dir(),
        help="folder of the domain files (default %(default)s)",
    )
    inspect.add_argument(
        "--study",
        type=int,
        default=None,
        help="overlay this study's recorded queries (needs --participant)",
    )
    inspect.add_argument(
        "--participant",
        type=int,
        default=None,
        help="the participant (by participant_id) whose queries --study overlays",
    )
    inspect.add_argument(
        "--database-url", default=None, help="the study server's database (default: its settings)"
    )
    inspect.set_defaults(handler=_inspect)


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _build(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from preflab_robots import robots
    from preflab_robots.build import build_domain

    if args.seed < 0:
        return _error("--seed must be non-negative")
    if args.n is not None and args.n < 10:
        return _error("--n must be at least 10")
    names = (
        robots.names() if args.domain == "all" else (robots.ALIASES.get(args.domain, args.domain),)
    )
    for name in names:
        robot = robots.get(name)
        total = args.n or robot.default_n
        with tqdm(total=total, desc=f"{name}: trajectories", unit="traj", file=sys.stderr) as bar:
            result = build_domain(
                name,
                seed=args.seed,
                out_dir=args.out,
                n=args.n,
                representation_kind=args.representation,
                scaling=args.scaling,
                progress=bar.update,
            )
        meta = result.domain.metadata
        rep = meta["representation"]
        gen = meta["generation"]
        print(
            f"{name}: {meta['n_items']} trajectories ({gen['attempts']} drawn), "
            f"{rep['kind']} {rep['dim']}-D, reconstruction error {rep['reconstruction_error']:.3f} "
            f"(generate {result.seconds['generate_s']:.1f} s, "
            f"represent {result.seconds['represent_s']:.1f} s) -> {result.path}"
        )
        if args.stills is not None:
            from preflab_robots.stills import write_stills

            for path in write_stills(name, result.domain, args.stills):
                print(f"  still {path}")
    return 0


class _Bars:
    """A tqdm bar per build stage (``preflab_robots.rq2.base.Progress``)."""

    def __init__(self) -> None:
        self._bar: Any = None

    def stage(self, name: str, total: int) -> None:
        from tqdm import tqdm

        self.close()
        self._bar = tqdm(total=total, desc=name, file=sys.stderr, dynamic_ncols=True)

    def advance(self, n: int = 1) -> None:
        if self._bar is not None:
            self._bar.update(n)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _domains_build(args: argparse.Namespace) -> int:
    from preflab_robots import robots, rq2

    if args.seed < 0:
        return _error("--seed must be non-negative")
    if args.jobs < 1:
        return _error("--jobs must be at least 1")
    if args.name in ROBOT_DOMAIN_NAMES:
        if args.n_items is not None and args.n_items < 10:
            return _error("--n-items must be at least 10")
        alias = {full: short for short, full in robots.ALIASES.items()}[args.name]
        robot_args = argparse.Namespace(**vars(args))
        robot_args.domain, robot_args.n, robot_args.representation = (
            alias,
            args.n_items,
            "autoencoder",
        )
        return _build(robot_args)
    if args.stills is not None and args.name != "robot-face":
        return _error(f"{args.name} has no still renderer yet (--stills: robot-face, robots)")
    spec = rq2.get(args.name)
    if args.n_items is not None and args.n_items < spec.min_n:
        return _error(f"--n-items must be at least {spec.min_n} for {args.name}")
    bars = _Bars()
    try:
        built = rq2.build(
            args.name,
            seed=args.seed,
            out_dir=args.out,
            n_items=args.n_items,
            jobs=args.jobs,
            scaling=args.scaling,
            progress=bars,
        )
    except rq2.MissingDependency as error:
        return _error(str(error))
    finally:
        bars.close()
    meta = built.domain.metadata
    asked = args.n_items or spec.default_n
    if meta["n_items"] < asked:
        print(
            f"note: {args.name} holds {meta['n_items']} of the {asked} items asked for "
            "(see its metadata['generation'])",
            file=sys.stderr,
        )
    scaling = meta["representation"]["scaling"]
    timings = ", ".join(f"{k.removesuffix('_s')} {v:.1f} s" for k, v in built.seconds.items())
    print(
        f"{args.name}: {meta['n_items']} items, {meta['representation']['kind']} {meta['dim']}-D, "
        f"{scaling['method']} scaling: median norm {scaling['median_norm']:.2f}, "
        f"{100 * scaling['share_in_outer_5pct']:.1f} % in the outer 5 % "
        f"({timings}) -> {built.path}"
    )
    if args.stills is not None and args.name == "robot-face":
        from preflab_robots.rq2.face_stills import write_stills

        for path in write_stills(built.domain, args.stills):
            print(f"  still {path}")
    return 0


def parse_ids(text: str | None, n: int) -> list[int]:
    """'0-9,20' -> [0..9, 20]; None -> every id. Raises ValueError naming the bad part."""
    if text is None:
        return list(range(n))
    ids: list[int] = []
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                ids.extend(range(lo, hi + 1))
            else:
                ids.append(int(part))
        except ValueError:
            raise ValueError(f"bad trajectory id range {part!r}") from None
    bad = [i for i in ids if not 0 <= i < n]
    if bad:
        raise ValueError(f"trajectory ids outside 0..{n - 1}: {bad[:5]}")
    return sorted(set(ids))


def _prerender(args: argparse.Namespace) -> int:
    import time

    from tqdm import tqdm

    from preflab_robots import domain as domain_file
    from preflab_robots import robots
    from preflab_robots.clips import ClipService
    from preflab_robots.render import RenderSettings

    name = robots.ALIASES.get(args.domain, args.domain)
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
        settings = RenderSettings(width=width, height=height, quality=args.quality)
        loaded = domain_file.read(domain_file.path_for(args.domains_dir, name), trajectories=False)
        ids = parse_ids(args.ids, loaded.n_items)
    except (KeyError, ValueError) as error:
        return _error(str(error).strip("'\""))
    if args.jobs < 1:
        return _error("--jobs must be at least 1")
    if not loaded.metadata.get("has_clips") or "media" in loaded.metadata:
        return _error(f"{name} has no clips to render (its items are media files or drawn live)")
    if not loaded.variants:
        variants = [""]  # its clips are the same under every task label
    else:
        variants = loaded.variants if args.variant == "all" else [args.variant]
    unknown = [v for v in variants if loaded.variants and v not in loaded.variants]
    if unknown:
        return _error(f"{name} has no variant {unknown[0]!r} ({', '.join(loaded.variants)})")
    started = time.perf_counter()
    with ClipService(
        cache_dir=args.cache_dir, domains_dir=args.domains_dir, jobs=args.jobs, settings=settings
    ) as service:
        total = len(ids) * len(variants)
        with tqdm(total=total, desc=f"{name} clips", unit="clip", file=sys.stderr) as bar:
            # Keep a bounded window in flight so the progress bar tracks real completions.
            window = 4 * args.jobs
            pending = [(v, i) for v in variants for i in ids]
            for start in range(0, len(pending), window):
                chunk = pending[start : start + window]
                for variant in {v for v, _ in chunk}:
                    service.prefetch(name, variant, [i for v, i in chunk if v == variant])
                for variant, i in chunk:
                    service.clip_path(name, variant, i)
                    bar.update(1)
        stats = service.stats
    elapsed = time.perf_counter() - started
    print(
        f"{total} clips in {elapsed:.1f} s: {stats.renders_finished} rendered, "
        f"{stats.cache_hits} already cached -> {args.cache_dir / name}"
    )
    return 0


def _inspect(args: argparse.Namespace) -> int:
    from preflab_robots import inspector

    if (args.study is None) != (args.participant is None):
        return _error("--study and --participant go together")
    try:
        handle = inspector.start(
            args.domain,
            domains_dir=args.domains_dir,
            host=args.host,
            port=args.port,
            variant=args.variant,
            study_id=args.study,
            participant_id=args.participant,
            database_url=args.database_url,
        )
    except (KeyError, ValueError, inspector.OverlayUnavailable) as error:
        return _error(str(error).strip("'\""))
    print(f"inspector for {handle.domain_name} at http://{args.host}:{handle.port} (Ctrl-C stops)")
    try:
        handle.wait()
    except KeyboardInterrupt:
        pass
    finally:
        handle.stop()
    return 0
