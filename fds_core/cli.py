"""The ``fds`` command: plan, reproduce, presets, schema.

Exit status: 0 on success; 2 for invalid input (a one-line message on stderr
naming the field, no traceback); 1 for an internal error.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NoReturn

from .inputs import one_line
from .scenario import PAPER_READING, Scenario, ScenarioError, load_scenario, preset_names, revalidate, scenario_schema
from .text import MissingPart, NotFinite, dumps

if TYPE_CHECKING:  # the CLI starts without the planner; a command imports what it runs
    from .result import PlanResult


class UsageError(Exception):
    """Bad input from the command line: exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _point(text: str) -> tuple[float, float]:
    """``X,Y``: two finite numbers."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), not {one_line(text)!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"expected X,Y (two finite numbers), not {one_line(text)!r}")
    return x, y


def _radius(text: str) -> float:
    """A finite length ≥ 0."""
    try:
        r = float(text)
    except ValueError:
        r = math.nan
    if not (math.isfinite(r) and r >= 0):
        raise argparse.ArgumentTypeError(f"expected a length >= 0 (map units), not {one_line(text)!r}")
    return r


def _add_plan_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "scenario",
        help="a preset name (see `fds presets`), a scenario JSON file, or a map file (.yaml, .map, .pgm, .png)",
    )
    p.add_argument("--start", type=_point, metavar="X,Y", help="the start (overrides the scenario's)")
    p.add_argument("--goal", type=_point, metavar="X,Y", help="the goal (overrides the scenario's)")
    p.add_argument(
        "--radius",
        type=_radius,
        dest="robot_radius",
        metavar="R",
        help="the robot's radius, map units (planner.robot_radius; default the scenario's, 0)",
    )
    p.add_argument("--nodes", type=int, help="path nodes, start and goal included")
    p.add_argument("--T", type=float, dest="T", help="temperature T of eqs. (2) and (4), map units")
    p.add_argument("--step", type=float, help="fixed step λ, map units")
    p.add_argument("--step-mode", choices=["fixed", "variable"], dest="step_mode")
    p.add_argument("--l0", type=float, help="variable step l̂ = max(G)·l0, map units")
    p.add_argument("--max-iterations", type=int, dest="max_iterations")
    p.add_argument("--collision-weight", type=float, dest="collision_weight")
    p.add_argument("--literal", action="store_true", help="use the paper's literal reading of every equation")
    from .planners import REGISTRY

    p.add_argument(
        "--planner",
        choices=list(REGISTRY),
        default="fds",
        help="the planner (default fds): "
        + ", ".join(f"{s.name} ({s.label})" for s in REGISTRY.values() if not s.ompl)
        + "; with the peers extra "
        + ", ".join(f"{s.name} ({s.label})" for s in REGISTRY.values() if s.ompl),
    )
    p.add_argument("--budget", type=float, help="OMPL planners: seconds to plan (default 0.2)")
    p.add_argument("--seed", type=int, help="OMPL planners: the random seed, 1 or more (default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    keys = ("nodes", "T", "step", "step_mode", "l0", "max_iterations", "collision_weight", "robot_radius")
    return {k: getattr(args, k) for k in keys if getattr(args, k) is not None}


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario named on the command line, with the flags' overrides applied (validated): a map file
    becomes a scenario on that map; ``--start``/``--goal`` are checked against its cells (UsageError)."""
    start, goal = getattr(args, "start", None), getattr(args, "goal", None)
    radius = getattr(args, "robot_radius", None)
    sc = load_scenario(args.scenario, radius=radius or 0.0)
    over = _overrides(args)
    if getattr(args, "literal", False):
        over = {**PAPER_READING, **over}
    sc = sc.with_planner(**over) if over else sc
    _check_ends(sc, start, goal)
    return sc.with_endpoints(start, goal) if start is not None or goal is not None else sc


def _check_ends(sc: Scenario, start: tuple[float, float] | None, goal: tuple[float, float] | None) -> None:
    """On a map, a start or goal outside it, in a blocked cell or nearer to one than the robot's radius is
    a UsageError naming it (the flag, when it came from one)."""
    from .mapscene import endpoint_problem

    r = sc.planner.robot_radius
    for name, flag in (("start", start), ("goal", goal)):
        p = flag if flag is not None else getattr(sc, name)
        label = f"--{name}" if flag is not None else name
        if sc.map is not None:
            problem = endpoint_problem(sc.map, label, p, r)
            if problem:
                raise UsageError(problem)
        elif not sc.bounds.contains(p):
            b = sc.bounds
            where = f"x {b.xmin:g} to {b.xmax:g}, y {b.ymin:g} to {b.ymax:g}"
            raise UsageError(f"{label} ({p[0]:g}, {p[1]:g}) lies outside the scenario's bounds ({where})")


def cmd_plan(args: argparse.Namespace) -> int:
    from . import backend
    from .planners import REGISTRY
    from .result import plan_document, scenario_facts

    spec = REGISTRY[args.planner]
    sc = scenario_from_args(args)
    if args.out is not None:
        from .export import check_out

        try:
            check_out(args.out)  # a bad name fails before the plan, not after
        except ValueError as e:
            raise UsageError(str(e)) from None
    if spec.ompl:
        return _plan_peer(args, sc)
    if args.budget is not None or args.seed is not None:
        raise UsageError(f"--budget and --seed apply to OMPL's planners, not to --planner {args.planner}")
    # numpy or the compiled kernel, whichever costs this one run less (fds_core.backend); elapsed_ms is
    # the plan alone, load_ms everything before it (start-up, kernel loading)
    result, engine, load_ms = backend.plan_once(sc, spec.plan)
    _write_out(args, sc, result, engine)
    if args.json:
        _print_json(plan_document(sc.name, result.summary(), engine, load_ms=load_ms, **scenario_facts(sc)))
        return 0
    p = sc.planner
    used = result.settings
    mode = f"fixed step λ = {used['step']:g}" if p.step_mode == "fixed" else f"variable step l̂ = max(G)·{used['l0']:g}"
    last = result.history[-1]
    clear = "collision-free" if result.collision_free else "IN COLLISION"
    print(f"{one_line(sc.name)}: {result.planner}, {mode}, T = {used['T']:g}, {p.nodes} nodes")
    print(f"  iterations     {result.iterations} ({result.stop_reason.replace('_', ' ')})")
    print(
        f"  energy         {result.initial_energy:.4f} -> {result.final_energy:.4f}"
        f"  (path {last.path:.4f}, collision {last.collision:.4f})"
    )
    print(f"  path length    {result.path_length:.4f}")
    print(f"  min clearance  {result.min_clearance:.4f} ({clear}{_radius_note(sc)})")
    if result.note:
        print(f"  note           {one_line(result.note)}")
    print(f"  planning time  {result.elapsed_ms:.1f} ms ({engine}), after {load_ms:.0f} ms of start-up")
    return 0


def _radius_note(sc: Scenario) -> str:
    r = sc.planner.robot_radius
    return f", the disc of radius {r:g}" if r else ""


def _write_out(args: argparse.Namespace, sc: Scenario, result: PlanResult, engine: str) -> None:
    """``--out path.csv|path.json``: the plan's path (and, in JSON, its figures) to a file."""
    if args.out is None:
        return
    from .export import write_path
    from .result import plan_document, scenario_facts

    try:
        write_path(args.out, plan_document(sc.name, result.summary(), engine, **scenario_facts(sc)))
    except ValueError as e:
        raise UsageError(str(e)) from None


def _plan_peer(args: argparse.Namespace, sc: Scenario) -> int:
    from . import peers
    from .result import plan_document, scenario_facts

    budget = peers.DEFAULT_BUDGET_S if args.budget is None else args.budget
    seed = peers.DEFAULT_SEED if args.seed is None else args.seed
    try:
        peers.check_arguments(args.planner, budget, seed)
    except ValueError as e:
        raise UsageError(f"--{e}") from None
    if not peers.available():
        raise UsageError(f"--planner {args.planner}: {peers.INSTALL_HINT}")
    from . import backend

    load_ms = backend.process_ms()
    result = peers.ompl_plan(sc, args.planner, budget=budget, seed=seed)
    _write_out(args, sc, result, "ompl")
    if args.json:
        # backend "ompl": OMPL's own compiled planners; load_ms the start-up before the plan, as for FDS
        _print_json(plan_document(sc.name, result.summary(), "ompl", load_ms=load_ms, **scenario_facts(sc)))
        return 0
    clear = "collision-free" if result.collision_free else "IN COLLISION"
    its = result.planner_iterations
    print(f"{one_line(sc.name)}: OMPL {peers.OMPL_PLANNERS[args.planner]}, budget {budget:g} s, seed {seed}")
    print(f"  status         {result.stop_reason.replace('_', ' ')}" + (f" ({its} iterations)" if its else ""))
    print(f"  path           {len(result.path)} waypoints, energy {result.final_energy:.4f}")
    print(f"  path length    {result.path_length:.4f}")
    print(f"  min clearance  {result.min_clearance:.4f} ({clear})")
    print(f"  planning time  {result.elapsed_ms:.1f} ms")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    from .crowds import orca_available, run
    from .dynamics import simulate

    if args.controller == "orca" and not orca_available():
        raise UsageError("--controller orca: ORCA needs the 'peers' extra (pip install 'fds-planner[peers]': pyrvo)")
    sc = load_scenario(args.scenario)
    predict = {"time": "time", "nearest": "nearest", "off": False}[args.prediction] if args.prediction else args.predict
    given = (("robot_speed", args.speed), ("max_steps", args.max_steps), ("predict", predict))
    sim = {k: v for k, v in given if v is not None}
    if sim:
        data = sc.model_dump()
        data["simulation"] = {**data["simulation"], **sim}
        sc = revalidate(data)
    result = simulate(sc) if args.controller == "fds" else run(sc, args.controller)
    if args.json:
        _print_json(result.summary())
        return 0
    print(f"{one_line(sc.name)}: robot speed {result.robot_speed:g} per step, {len(sc.obstacles)} obstacle(s)")
    print(
        f"{'step':>4}  {'iterations':>10}  {'initial E':>9}  {'final E':>9}  {'robot x':>8}  {'robot y':>8}"
        f"  {'clearance':>9}  note"
    )
    for st in result.steps:
        note = "waited" if st.waited else ("" if st.planned else "walked on, no plan")
        if not st.safe:
            note = (note + " UNSAFE").strip()
        print(
            f"{st.step:>4}  {st.iterations:>10}  {st.initial_energy:>9.4f}  {st.final_energy:>9.4f}"
            f"  {st.robot[0]:>8.4f}  {st.robot[1]:>8.4f}  {st.clearance:>9.4f}  {note}"
        )
    reached = "reached the goal" if result.reached_goal else "did NOT reach the goal"
    print(
        f"{reached} in {len(result.steps)} steps; min clearance {result.min_clearance:.4f};"
        f" waited {result.waits} step(s); {result.elapsed_ms:.0f} ms"
    )
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    rows: list[dict[str, Any]] = []
    for name in preset_names():
        sc = load_scenario(name)
        rows.append({"name": name, "description": sc.description, "obstacles": len(sc.obstacles)})
    if args.json:
        _print_json(rows)
    else:
        width = max(len(r["name"]) for r in rows)
        for r in rows:
            print(f"{r['name']:<{width}}  {r['description']}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    _print_json(scenario_schema(), indent=2)
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .reproduce import reproduce

    reproduce(args.out, progress=None if args.quiet else _progress)
    print(f"wrote {args.out}/report.md, results.json and figures")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from . import bench

    progress = None if args.json else _progress
    if args.radius and not args.maps:
        raise UsageError("--radius: the maps bench's robot radius, given with --maps")
    if args.success or args.peers or args.crowds or args.maps:
        parts = _bench_tables(args, progress)
    else:
        parts = _bench_full(args, progress)
    print(bench.write(parts, args.out, args.json))
    return 0


def _bench_full(args: argparse.Namespace, progress: Callable[[str], None] | None) -> list[Any]:
    """``fds bench``: the planners, the visualiser (unless ``--no-app``) and the start-up."""
    from . import bench
    from .startup import startup

    kw: dict[str, Any] = {}
    if args.quick:
        kw = {"sweep_n": (50, 100, 200), "sweep_m": (1, 10), "main_cases": bench.cases()[:1]}
    caption = "cost per iteration against N and M"
    parts = [bench.Part("planner", "Planners", bench.run(progress, **kw), bench.plot, "bench_scaling.png", caption)]
    from .bench.scale import far_bench

    if progress is not None:
        progress("obstacles far from the path: 100, 1,024 and 10,000 in all")
    parts.append(bench.Part("far", "Obstacles far from the path", far_bench(args.quick)))
    if not args.no_app:
        app_bench = app_part("bench", "fds bench (the visualiser's figures; --no-app leaves them out)")
        parts.append(bench.Part("app", "Visualiser", app_bench(progress)))
    if progress is not None:
        progress("start-up: one-off fds plan runs against the interpreter's floor")
    parts.append(bench.Part("startup", "Start-up", startup(3 if args.quick else 9)))
    return parts


def _bench_tables(args: argparse.Namespace, progress: Callable[[str], None] | None) -> list[Any]:
    """``fds bench --success``, ``--peers`` and/or ``--maps``: those tables only (each takes minutes in full)."""
    from . import bench, peers

    if args.peers and not peers.available():
        raise UsageError(f"--peers: {peers.INSTALL_HINT}")
    parts = []
    if args.success:
        kw: dict[str, Any] = {"ns": (20, 40), "ms": (1, 5), "scenes": 4, "per_m": 2} if args.quick else {}
        heading = "Success on generated solvable scenes"
        parts.append(
            bench.Part("success", heading, bench.success(progress, **kw), bench.plot_success, "bench_success.png")
        )
    if args.peers:
        kw = {"repeats": 1, "budget": 0.05, "scenes": 2, "presets": ["paper-static"], "reach_budget": 0.5}
        data = bench.peers_bench(progress, **(kw if args.quick else {}))
        parts.append(bench.Part("peers", "FDS and OMPL's planners", data, bench.plot_peers, "bench_peers.png"))
    if args.crowds:
        from .bench.crowds import crowds

        data = crowds(progress, counts=(10,), seeds=2) if args.quick else crowds(progress)
        parts.append(bench.Part("crowds", "Crowds: FDS against ORCA", data))
    if args.maps:
        from .bench import maps

        data = maps.maps_bench(progress, quick=args.quick, radius=args.radius)
        parts.append(bench.Part("maps", "Occupancy maps", data, maps.plot_maps, "bench_maps.png"))
    return parts


#: The visualiser registers its parts under this entry-point group (``pyproject.toml``): ``serve`` (the
#: server) and ``bench`` (its figures in ``fds bench``).  The core finds them there and never imports the app.
APP_ENTRY_POINTS = "fds_planner.app"


def app_part(name: str, command: str) -> Callable[..., Any]:
    """The visualiser's part ``name`` (see :data:`APP_ENTRY_POINTS`); UsageError saying how to install it."""
    from importlib.metadata import entry_points

    found = list(entry_points(group=APP_ENTRY_POINTS, name=name))
    if not found:
        raise UsageError(f"{command}: the visualiser is not installed (in a checkout: pip install .)")
    try:
        part: Callable[..., Any] = found[0].load()
    except ImportError as e:  # the app is registered but one of its dependencies is missing
        missing = e.name or "a dependency"
        raise UsageError(
            f"{command}: the visualiser cannot start: {missing} is not installed"
            f" (pip install {missing}; in a checkout: pip install .)"
        ) from None
    return part


def cmd_serve(args: argparse.Namespace) -> int:
    serve = app_part("serve", "fds serve")
    sc = load_scenario(args.scenario)
    return serve(
        sc,
        host=args.host,
        port=args.port,
        token=args.token,
        token_file=args.token_file,
        no_token=args.no_token,
        allow_origins=args.allow_origins,
        allow_hosts=args.allow_hosts,
        max_sessions=args.max_sessions,
    )


def _print_json(obj: Any, **kw: Any) -> None:
    """One JSON object on stdout, strictly (:func:`fds_core.result.dumps`: no NaN, no infinity)."""
    print(dumps(obj, **kw))


def _progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fds", description="Mobile-robot path planning by four-direction search (FDS).")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_serve(sub)
    p = sub.add_parser("plan", help="plan once, headless")
    _add_plan_flags(p)
    p.add_argument("--out", help="also write the path to this file: .csv (i,x,y) or .json (with the figures)")
    p.set_defaults(func=cmd_plan)
    _add_simulate(sub)
    p = sub.add_parser("reproduce", help="the paper's experiments: figures, report.md, results.json")
    p.add_argument("--out", default="reproduction", help="output folder (default: ./reproduction)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=cmd_reproduce)
    _bench_arguments(sub.add_parser("bench", help="the performance benchmark (figures, never pass/fail)"))
    p = sub.add_parser("presets", help="list the built-in scenarios")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_presets)
    p = sub.add_parser("schema", help="print the JSON Schema of a scenario file")
    p.set_defaults(func=cmd_schema)
    return parser


def _add_serve(sub: Any) -> None:
    """``fds serve``'s arguments."""
    p = sub.add_parser("serve", help="the interactive visualiser in the browser")
    p.add_argument("--host", help="address to bind (default 127.0.0.1, env FDS_HOST)")
    p.add_argument("--port", type=int, help="port (default 8080, env FDS_PORT)")
    p.add_argument(
        "--scenario",
        default="paper-static",
        help="a preset name, a scenario file, or a map file (.yaml, .map, .pgm, .png)",
    )
    p.add_argument(
        "--token",
        help="the token the browser must present (default: a random one when listening beyond loopback; env"
        " FDS_TOKEN); other users of this machine see it in ps: prefer --token-file or FDS_TOKEN",
    )
    p.add_argument(
        "--token-file",
        dest="token_file",
        metavar="FILE",
        help="read the token from FILE's first line (not shown in ps; env FDS_TOKEN_FILE)",
    )
    p.add_argument(
        "--no-token", action="store_true", dest="no_token", help="no token even beyond loopback (with a warning)"
    )
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        dest="allow_origins",
        metavar="ORIGIN",
        help="also accept websockets from pages at ORIGIN, e.g. https://fds.example.com, or '*' for any"
        " (repeatable; env FDS_ALLOW_ORIGINS)",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        dest="allow_hosts",
        metavar="NAME",
        help="also answer requests for host NAME, e.g. behind a reverse proxy, or '*' for any"
        " (repeatable; env FDS_ALLOW_HOSTS)",
    )
    p.add_argument(
        "--max-sessions",
        type=int,
        dest="max_sessions",
        metavar="N",
        help="browser tabs served at once, each a session; the others wait for a free one (default 40: what"
        " 2 cores serve with an edit re-planned within 1 s, see docs/deployment.md; env FDS_MAX_SESSIONS)",
    )
    p.set_defaults(func=cmd_serve)


def _bench_arguments(p: argparse.ArgumentParser) -> None:
    """``fds bench``'s arguments."""
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-app", action="store_true", help="planners only, not the visualiser")
    p.add_argument("--out", help="also write bench.md, bench.json and bench_scaling.png into this folder")
    p.add_argument("--quick", action="store_true", help="a small subset (seconds, for a smoke test)")
    p.add_argument(
        "--success",
        action="store_true",
        help="only the success table: FDS on generated solvable scenes against N and M (bench_success.png)",
    )
    p.add_argument(
        "--peers",
        action="store_true",
        help="only the peers' table: FDS against OMPL's planners on the same scenes (needs the peers extra)",
    )
    p.add_argument(
        "--crowds",
        action="store_true",
        help="only the crowds' table: the dynamic run among 10, 30 and 50 moving obstacles, FDS against ORCA",
    )
    p.add_argument(
        "--maps",
        action="store_true",
        help="only the maps' table: FDS and RRTConnect on generated occupancy maps against the octile optimum",
    )
    p.add_argument(
        "--radius",
        type=_radius,
        default=0.0,
        metavar="R",
        help="--maps: the robot's radius in map units (cells on the generated maps, metres on the SLAM map's"
        " 0.05 m cells; default 0)",
    )
    p.set_defaults(func=cmd_bench)


def _add_simulate(sub: Any) -> None:
    """``fds simulate``'s arguments."""
    p = sub.add_parser("simulate", help="the dynamic run: obstacles move, the robot advances and replans")
    p.add_argument("scenario", help="a preset name (e.g. paper-dynamic), a scenario JSON file or a map file")
    p.add_argument("--speed", type=float, help="robot speed, map units per step")
    p.add_argument("--max-steps", type=int, dest="max_steps", help="give up after this many steps")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--controller", choices=("fds", "orca"), default="fds", help="who steers the robot: FDS, or ORCA (peers extra)"
    )
    p.add_argument(
        "--predict",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="plan against where each obstacle will be when the robot reaches it; --no-predict: where it is now"
        " (the paper's reading); default: the scenario's simulation.predict",
    )
    p.add_argument(
        "--prediction",
        choices=("time", "nearest", "off"),
        default=None,
        help="how the plan sees the moving obstacles: time (where each will be when the robot reaches each part of"
        " the path, --predict), nearest (each at one place: where the robot comes nearest it), off (--no-predict)",
    )
    p.set_defaults(func=cmd_simulate)


def _join_points(argv: Sequence[str]) -> list[str]:
    """``--start -2,0`` as ``--start=-2,0``: argparse would take a negative X for a flag of its own."""
    out: list[str] = []
    it = iter(argv)
    for tok in it:
        if tok in ("--start", "--goal"):
            nxt = next(it, None)
            if nxt is None:
                out.append(tok)
                break
            out.append(f"{tok}={nxt}" if nxt.startswith("-") and nxt[1:2] in "0123456789." else tok)
            if not out[-1].startswith(f"{tok}="):
                out.append(nxt)
        else:
            out.append(tok)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(_join_points(sys.argv[1:] if argv is None else argv))
        func: Callable[[argparse.Namespace], int] = args.func
        return func(args)
    except (UsageError, ScenarioError, MissingPart) as e:
        print(f"fds: error: {e}", file=sys.stderr)
        return 2
    except NotFinite as e:  # a figure the run could not compute: say which, rather than print a bare NaN
        print(f"fds: error: the plan failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as e:  # an internal error: say what, not where
        if os.environ.get("FDS_DEBUG"):
            raise
        print(f"fds: internal error: {type(e).__name__}: {e} (set FDS_DEBUG=1 for a traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
