"""The bad-input table of issue 12: each input run through ``squeezelab`` from a scratch folder, with its exit
code, the first line of its message, whether a traceback was printed and what was left behind.

    python docs/bad_inputs.py [--code DIR] > table.md

``--code DIR`` runs another checkout's packages (``PYTHONPATH=DIR``), e.g. a ``git worktree`` of an older
commit, for a before/after table. Every row runs under a 6 GiB address-space limit (``ulimit -v``), so an
input that asks for more memory fails instead of taking the machine.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHORT = "--set run.warmup.enabled=false --set run.steps=5"


def rows(scenes: Path) -> list[tuple[str, str, str]]:
    """(label, set-up shell, squeezelab arguments); the set-up runs in the scratch folder first."""
    ch, st = scenes / "channel.toml", scenes / "study_squeeze.toml"
    return [
        ("-o an existing file", "echo earlier > out.h5", f"run {ch} -o out.h5 {SHORT}"),
        ("-o the scene file itself", f"cp {ch} s.toml", f"run s.toml -o s.toml {SHORT}"),
        ("-o a folder", "mkdir out.h5", f"run {ch} -o out.h5 {SHORT}"),
        ("-o under a file", "echo x > f", f"run {ch} -o f/out.h5 {SHORT}"),
        ("-o unwritable (/proc)", "", f"run {ch} -o /proc/out.h5 {SHORT}"),
        ("scene is a folder", "mkdir sc", "run sc -o out.h5"),
        ("scene not UTF-8", "printf '\\377\\376[units]' > s.toml", "run s.toml -o out.h5"),
        ("scene missing", "", "run nope.toml -o out.h5"),
        ("empty scene", ": > s.toml", "run s.toml -o out.h5"),
        ("comment-only scene", "echo '# nothing' > s.toml", "check s.toml"),
        ("no stop condition", f"sed '/^\\[run/,$d' {ch} > s.toml && printf '[run.warmup]\\nenabled = false\\n' >> s.toml",
         "run s.toml -o out.h5"),
        ("geometry.length = 64.8 (um for m)", "", f"run {ch} -o out.h5 --set geometry.length=64.8"),
        ("units.grid_spacing = 1e-8", "", f"run {ch} -o out.h5 --set units.grid_spacing=1e-8"),
        ("cell.vertices = 1e8", "", f"run {st} -o out.h5 --set membrane_model.cell.vertices=100000000"),
        ("cell.radius = 1 (m)", "", f"check {st} --set membrane_model.cell.radius=1.0"),
        ("mesh_file missing (.stl)", "", f"check {st} --set membrane_model.cell.mesh_file=cell.stl"),
        ("bad --set path", "", f"run {ch} -o out.h5 --set fluid.viscosty=1e-3"),
        ("--set value of the wrong type", "", f"run {ch} -o out.h5 --set fluid.viscosity=water"),
        ("--resume a missing file", "", "run --resume gone.h5"),
        ("--resume --set the physics", f"timeout -s INT 25 {sys.executable} -m core.cli run {ch} -o r.h5 "
                                       "--set run.warmup.enabled=false --set run.steps=3000000 >/dev/null 2>&1; true",
         "run --resume r.h5 --set fluid.viscosity=2e-3"),
        ("--version", "", "--version"),
        ("reproduce --jobs 0", "", "reproduce --jobs 0 -o rep"),
        ("reproduce --cases X", "", "reproduce --cases X -o rep"),
        ("plot a text file", "echo x > t.h5", "plot t.h5"),
        # 24 December 2026, the audit of what reaches the user
        ("-o named as the sidecar (r.xmf)", "", f"run {ch} -o r.xmf {SHORT}"),
        ("-o beside an earlier OUT.xmf", "echo notes > side.xmf", f"run {ch} -o side.h5 {SHORT}"),
        ("plot a folder", "mkdir d", "plot d"),
        ("reproduce -o a file", "echo x > f", "reproduce --cases V1 -o f"),
        ("reproduce --cases ''", "", "reproduce --cases '' -o rep"),
        ("reproduce --help", "", "reproduce --help"),
        ("nucleus larger than its cell", "", f"check {st} --set membrane_model.nucleus.radius=7e-6"),
        ("run.steps = 1e30", "", f"check {ch} --set run.steps=1e30"),
        ("bench lbm beyond the memory", "", "bench lbm --shape 100000,100000,100000"),
        ("--set 'fluid={density=2000}'", "", f"check {st} --set 'fluid={{density=2000}}'"),
        ("--set with a quoted key", "", f"check {st} --set '\"fluid\".density=2000'"),
        ("cell radius 7.6 um in the 15 um channel", "", f"check {st} --set membrane_model.cell.radius=7.6e-6"),
        ("cell centre beyond the periodic length", "",
         f"check {st} --set 'membrane_model.cell.center=[80e-6,7.5e-6,7.5e-6]'"),
    ]


def run_row(setup: str, args: str, env: dict) -> tuple[int, str, bool, list[str]]:
    with tempfile.TemporaryDirectory() as tmp:
        if setup:
            subprocess.run(["bash", "-c", setup], cwd=tmp, env=env, timeout=120)
        before = set(os.listdir(tmp))
        cmd = f"ulimit -v {6 * 1024 * 1024}; exec {sys.executable} -m core.cli {args}"
        try:
            r = subprocess.run(["bash", "-c", cmd], cwd=tmp, env=env, capture_output=True, text=True, timeout=300)
            code, err = r.returncode, (r.stderr or r.stdout)
        except subprocess.TimeoutExpired:
            code, err = "timeout", ""
        left = sorted(set(os.listdir(tmp)) - before)
        subprocess.run(["chmod", "-R", "u+w", tmp])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    trace = any(ln.startswith("Traceback") for ln in lines)
    first = next((ln for ln in lines if ln.startswith(("error", "warning", "squeezelab", "interrupted"))),
                 lines[-1] if lines else "")
    return code, first, trace, left


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", default=str(REPO), help="checkout whose packages run (default: this one)")
    args = ap.parse_args()
    code_dir = Path(args.code).resolve()
    env = dict(os.environ, PYTHONPATH=str(code_dir), NUMBA_NUM_THREADS="1")
    print("| input | exit | message (first line) | traceback | left behind |\n|---|---|---|---|---|")
    for label, setup, cli in rows(code_dir / "scenes"):
        code, first, trace, left = run_row(setup, cli, env)
        msg = first.replace("|", "\\|").replace(str(code_dir), "")
        msg = msg if len(msg) <= 150 else msg[:147] + "..."
        print(f"| {label} | {code} | {msg} | {'yes' if trace else 'no'} | {', '.join(left) or '-'} |", flush=True)


if __name__ == "__main__":
    if shutil.which("bash") is None:
        sys.exit("needs bash")
    main()
