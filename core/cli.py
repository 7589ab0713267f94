"""The ``squeezelab`` command: run | check | plugins | bench (and commands contributed by plugins).

Exit codes: 0 success, 2 bad input (scene, override, option), 3 a run stopped by a failure (blow-up,
broken invariant; the output file holds the last good state), 4 the scene fails its pre-run stability
check (``squeezelab check``; ``run`` refuses it and runs nothing unless ``--force``), 130 interrupted (Ctrl-C),
143 stopped by SIGTERM, 129 by SIGHUP (the state reached is written, as for Ctrl-C).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from core import console
from core.errors import SceneError, WorkerLostError


def names_option(flag: str, text: str | None, default, known) -> tuple:
    """The comma-separated names of a command-line option (``default`` when not given), each checked
    against ``known``; an unknown one is a SceneError naming the option and the allowed names."""
    if text is not None and not text.strip(", "):
        raise SceneError(flag, text, "names nothing: give names among: " + ", ".join(known) + " (or leave the option "
                                     "out for the default)")
    names = tuple(n.strip() for n in text.split(",") if n.strip()) if text else tuple(default)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise SceneError(flag, ",".join(unknown), "must be among: " + ", ".join(known))
    return names


def _probe_writable(folder: Path, name: str) -> None:
    """Create ``folder`` if need be and write and remove the file ``name`` in it (OSError where it cannot): an
    output is refused before the run, not found unwritable at its end. Leaves nothing behind."""
    folder.mkdir(parents=True, exist_ok=True)
    probe = folder / name
    with open(probe, "wb"):
        pass
    probe.unlink()


def output_folder(flag: str, path) -> Path:
    """The output folder of a sweep command (``-o``), created if need be; a SceneError naming it when it is a file,
    lies under one, or cannot be created or written (before anything runs)."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise SceneError(flag, str(out), "is a file: give a folder for the results")
    try:
        _probe_writable(out, ".squeezelab-probe")
    except OSError as e:
        raise SceneError(flag, str(out), f"cannot be created or written: {e.strerror or e}") from None
    return out


def jobs_option(jobs: int) -> int:
    if jobs < 1:
        raise SceneError("--jobs", jobs, "must be at least 1")
    return jobs


def claim_output(out: Path, overwrite: bool, keep: tuple = ()) -> None:
    """Refuse to write ``out`` over a file that exists (unless ``overwrite``) or over one of ``keep`` (the
    scene file, ever). Nothing is removed here (``remove_sidecars`` runs once the run starts)."""
    if any(out.resolve() == Path(k).resolve() for k in keep):
        raise SceneError("-o", str(out), "is the scene file itself: give another output path")
    if out.is_dir():
        raise SceneError("-o", str(out), "is a folder: give a file path, e.g. OUT.h5")
    from core.output import sidecars
    sides = sidecars(out)
    if any(out.resolve() == side.resolve() for side in sides):
        raise SceneError("-o", str(out), "is a name the output's own XDMF sidecar takes (OUT.xmf, OUT.meshes.xmf): "
                                         "give the HDF5 file a name such as OUT.h5")
    if out.exists() and not overwrite:
        raise SceneError("-o", str(out), "exists: give another output path, or --overwrite to replace it "
                                         "(and its .xmf sidecars)")
    stale = [str(side) for side in sides if side.exists()]
    if stale and not overwrite:
        raise SceneError("-o", str(out), f"would replace {' and '.join(stale)}, written beside it before: give "
                                         "another output path, or --overwrite to replace them")
    parent = out.parent if str(out.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise SceneError("-o", str(out), f"lies under {parent}, which is a file, not a folder")
    try:                                   # can the run write there?
        _probe_writable(parent, out.name + ".probe")
    except OSError as e:
        raise SceneError("-o", str(out), f"cannot be written: {e.strerror or e}") from None


def remove_sidecars(out: Path) -> None:
    """Remove the sidecars of an output file about to be replaced, so no stale one outlives it."""
    from core.output import sidecars
    for side in sidecars(out):
        if side.is_file():
            side.unlink()


def cmd_run(args) -> int:
    from core.registry import default_registry
    from core.runner import Runner
    from core.scene import load_scene, scene_file

    registry = default_registry()
    if args.resume or not args.scene:                     # `run --resume OUT.h5 [-o NEW.h5]`
        if not args.resume or args.scene:
            raise SceneError("run", args.scene or args.resume, "give a scene, or --resume OUT.h5 without one (the "
                             "file's scene is used; --set may change its stop conditions and failure thresholds)")
        if args.output and Path(args.output).resolve() != Path(args.resume).resolve():
            claim_output(Path(args.output), args.overwrite)
        if args.dry_run:
            raise SceneError("--dry-run", args.resume, "prints what a scene builds: give the scene, not --resume")
        runner = Runner.resume(args.resume, registry, args.output, overrides=args.set)
        out_path = runner.out_path
    else:
        scene_path = scene_file(args.scene, registry)
        scene = load_scene(scene_path, registry, args.set)
        _report_fidelity(scene, registry, scene_path)
        out_path = Path(args.output) if args.output else Path(scene_path.stem + ".h5")
        if not args.dry_run:
            claim_output(out_path, args.overwrite, keep=(scene_path,))
        if args.dry_run:                      # build everything, run and write nothing
            import tempfile
            with tempfile.TemporaryDirectory() as tmp:
                print(Runner(scene, registry, Path(tmp) / "dry-run.h5").describe())
            return 0
        from core import compile_ahead
        ahead = compile_ahead.start(scene_path, list(args.set), scene)  # the cell's kernels, beside the warm-up
        try:
            return _build_and_run(args, scene, registry, out_path)
        finally:
            compile_ahead.stop(ahead)
    return _execute(args, runner, out_path)


def _build_and_run(args, scene, registry, out_path) -> int:
    """``squeezelab run SCENE`` from building the runner on: the pre-run guard, then the run."""
    from core.runner import Runner
    runner = Runner(scene, registry, out_path)
    console.detail(runner.describe())
    if not runner.has_work():
        raise SceneError("run", None, "has no stop condition and nothing that runs by itself: give run.steps, "
                                      "run.duration or run.until_steady = true, or keep run.warmup enabled")
    if not args.force:                    # the pre-run stability guard: refuse, run nothing (exit 4)
        from core.stability import guard, in_one_line
        bad, reported, warned = guard(runner.sim)
        if warned:                        # warning-level limits: the run goes on, said first (and recorded)
            print("warning: the scene passes its stability check with warnings (`squeezelab check` lists every "
                  "limit):\n" + "\n".join(f"  {w.path}: {w.message}" for w in warned), file=sys.stderr)
            runner.record(stability_guard_warnings=in_one_line(warned))
        if reported:
            print("warning: the scene fails its stability check and runs (run.stability_guard = \"report\"):\n"
                  + "\n".join(f"  {b.path}: {b.message}" for b in reported), file=sys.stderr)
            runner.record(stability_guard_failures=in_one_line(reported))
        elif bad:
            print("error: the scene fails its stability check (`squeezelab check` lists every limit; --force "
                  "runs it anyway):\n" + "\n".join(f"  {b.path}: {b.message}" for b in bad), file=sys.stderr)
            return EXIT_UNSTABLE
    return _execute(args, runner, out_path)


def _execute(args, runner, out_path) -> int:
    """Run a built (or resumed) runner and report its result (``squeezelab run``)."""
    if args.overwrite and not (args.resume and Path(out_path).resolve() == Path(args.resume).resolve()):
        remove_sidecars(Path(out_path))
    code = runner.execute()
    if code == 0:
        sim = runner.sim
        d = sim.derived()
        console.info(f"wrote {out_path} ({sim.step} steps, {sim.wall_time:.1f} s wall)")
        for comp in sim.all_components():    # each component's own words on its result (Component.summary)
            for line in getattr(comp, "summary", lambda: [])():
                console.info(f"  {line}")
        for key, note in d.items():          # a model that ran outside the range it was derived for says so
            if key.endswith("_range") and isinstance(note, str) and note:
                print(f"  note: {key[:-len('_range')].replace('_', ' ')} outside its data: {note}", file=sys.stderr)
    return code


def _report_fidelity(scene, registry, scene_path):
    """Say which chart setting ``[fidelity] mode = "auto"`` chose (stderr)."""
    if scene.fidelity is not None and scene.fidelity.chosen:
        from core.fidelity import describe
        print(describe(scene.raw, registry, Path(scene_path).resolve().parent), file=sys.stderr)


EXIT_UNSTABLE = 4
"""Exit code of ``check`` and ``run`` for a scene that fails its stability check."""


def cmd_check(args) -> int:
    """``squeezelab check SCENE.toml``: build the scene (nothing is run) and print every stability limit of
    its components (core.stability) as OK, WARN or FAIL; exit 4 when one fails, else 0."""
    from core.registry import default_registry
    from core.scene import load_scene, scene_file
    from core.simulation import Simulation
    from core.stability import check_scene, failed, format_limits

    registry = default_registry()
    scene_path = scene_file(args.scene, registry)
    scene = load_scene(scene_path, registry, args.set)
    _report_fidelity(scene, registry, scene_path)
    limits = check_scene(Simulation(scene, registry))
    bad = failed(limits)
    if args.json:
        print(json.dumps({"scene": args.scene, "ok": not bad, "limits": [lim.as_dict() for lim in limits]},
                         indent=1))
    else:
        print(format_limits(limits))
        warn = sum(lim.status == "WARN" for lim in limits)
        print(f"{len(limits)} limits: " + (f"{len(bad)} FAIL, `squeezelab run` refuses this scene (--force runs it)"
                                         if bad else "all pass") + (f", {warn} WARN" if warn else ""))
    return EXIT_UNSTABLE if bad else 0


def cmd_plugins(args) -> int:
    from core.registry import default_registry
    reg = default_registry()
    from core.scene import describe
    rows = [{"kind": s.kind, "name": s.name, "provider": s.provider, "summary": s.summary,
             "citation": s.citation,
             "options": [dict(zip(("name", "default", "unit", "doc"), r)) for r in describe(s.config_cls)]
             if s.config_cls is not None else []} for s in reg.all()]
    bench = [{"name": b.name, "provider": b.provider, "summary": b.summary} for b in reg.benchmarks.values()]
    scenes = [{"name": n, "path": p} for n, p in sorted(reg.scenes.items())]
    if args.json:
        print(json.dumps({"components": rows, "benchmarks": bench, "scenes": scenes}, indent=1))
        return 0
    kind = None
    for r in rows:
        if r["kind"] != kind:
            kind = r["kind"]
            print(f"{kind}:")
        print(f"  {r['name']:<16} [{r['provider']}]  {r['summary']}")
    if bench:
        print("bench targets:")
        for b in bench:
            print(f"  {b['name']:<16} [{b['provider']}]  {b['summary']}")
    if scenes:
        print("shipped scenes (`squeezelab run NAME` from any folder):")
        for sc in scenes:
            print(f"  {sc['name']:<16} {sc['path']}")
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("squeezelab")
    except PackageNotFoundError:        # run from a source tree that is not installed
        return "(not installed)"


def _verbosity_options(parser, default):
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-v", "--verbose", dest="verbosity", action="store_const", const=1, default=default,
                   help="also say what a run builds (components, the ordered operations of a time step)")
    g.add_argument("-q", "--quiet", dest="verbosity", action="store_const", const=-1, default=default,
                   help="only errors and warnings on stderr (no progress)")


def build_parser():
    from core.registry import default_registry
    from core.scene import add_override_arguments
    p = argparse.ArgumentParser(
        prog="squeezelab", description="Simulate drug delivery by cell squeezing.",
        epilog="exit codes: 0 done; 1 stability-map found an unstable run the guard passed; 2 bad input (the "
               "message names the field); 3 a run stopped by a failure (the file holds the last good state); "
               "4 the scene fails its stability check; 130 Ctrl-C, 143 SIGTERM, 129 SIGHUP (the state reached "
               "is written)")
    p.add_argument("--version", action="version", version=f"squeezelab {_version()}")
    _verbosity_options(p, 0)
    common = argparse.ArgumentParser(add_help=False)
    _verbosity_options(common, argparse.SUPPRESS)      # `squeezelab run -q ...` as well as `squeezelab -q run ...`
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", parents=[common], help="run a scene (TOML, SI units)")
    r.add_argument("scene", nargs="?", help="scene file, e.g. scenes/channel.toml")
    r.add_argument("-o", "--output", help="HDF5 output file (default: <scene name>.h5; with --resume: OUT.h5)")
    r.add_argument("--resume", metavar="OUT.h5", help="continue an interrupted (or failed) run from the "
                   "checkpoint in its output file, with the same NUMBA_NUM_THREADS for a bit-identical result")
    add_override_arguments(r)
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file (and its .xmf "
                   "sidecars); without it an existing file is refused and nothing is written")
    r.add_argument("--force", action="store_true", help="run even when the scene fails its stability check "
                   "(see `squeezelab check`); the run-time checks still stop a blow-up (exit 3)")
    r.add_argument("--dry-run", action="store_true", help="build the scene and print its components and the "
                   "ordered operations of a time step with their intervals; nothing is run or written")
    r.set_defaults(func=cmd_run)

    c = sub.add_parser("check", parents=[common], help="build a scene (nothing run) and check its numerical stability limits")
    c.add_argument("scene", help="scene file, e.g. scenes/study_squeeze.toml")
    add_override_arguments(c, "override a scene value by its TOML path, as for run")
    c.add_argument("--json", action="store_true", help="the limits as JSON")
    c.set_defaults(func=cmd_check)

    pl = sub.add_parser("plugins", parents=[common], help="list every registered component")
    pl.add_argument("--json", action="store_true")
    pl.set_defaults(func=cmd_plugins)

    reg = default_registry()
    b = sub.add_parser("bench", parents=[common], help="benchmarks (speed is measured here, never in tests)")
    bsub = b.add_subparsers(dest="target", required=True)
    for spec in reg.benchmarks.values():
        bp = bsub.add_parser(spec.name, parents=[common], help=spec.summary, conflict_handler="resolve")
        spec.add_arguments(bp)
        bp.set_defaults(func=spec.run)
    for spec in reg.commands.values():
        if spec.name in sub.choices:         # a plugin's command named like one of ours (run, check, bench, ...)
            print(f"warning: the command {spec.name!r} of the plugin {spec.provider!r} is named like squeezelab's "
                  "own and is left out (rename it)", file=sys.stderr)
            continue
        cp = sub.add_parser(spec.name, parents=[common], help=spec.summary, conflict_handler="resolve")
        spec.add_arguments(cp)
        cp.set_defaults(func=spec.run)
    return p


def argv_command(argv) -> str | None:
    """The subcommand named on the command line (``run``, ``check``, ...), or None."""
    words = [w for w in (sys.argv[1:] if argv is None else argv) if not w.startswith("-")]
    return words[0] if words else None


def main(argv=None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        console.set_verbosity(args.verbosity)
        return int(args.func(args) or 0)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except WorkerLostError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:             # outside a run's own handling (building a scene, a mesh, the kernels)
        print("interrupted" + (" before the run started: nothing was written" if argv_command(argv) == "run"
                               else ""), file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
