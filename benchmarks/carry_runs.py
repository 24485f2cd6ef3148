"""Carries unfinished runs from one checkout to the next: their small checkpoints committed.

A sweep's runs live in ``outputs/experiments/<experiment>_<recipe>/`` (ignored by git). A
run that is still going when a working session ends is lost if the next session starts from
a fresh checkout. ``save`` copies what an exact resume needs into
``results/resume/<folder>/``: each unfinished run's ``checkpoint.pt`` (as ``<run>.pt.gz``,
gzip-compressed), the populations' state files (likewise) and the folder's ``manifest.json``;
``restore`` puts them back (folders saved before the compression hold plain ``.pt`` files: taken
as they are), and the sweep's own command then resumes every run where it stopped.

Usage:
    python benchmarks/carry_runs.py save outputs/experiments/fig3b_faithful [...] [--max-mb 2]
    python benchmarks/carry_runs.py save outputs/experiments/fig3a_faithful --delta --max-mb 4
    python benchmarks/carry_runs.py restore results/resume/fig3b_faithful [...] [--force]

``--delta`` stores each run's networks XOR their values at update 0 (``carry_delta.py``: the
rows of a crafting run's sparse tables that training never touched become zeros), as
``<run>.delta.pt.gz``; ``restore`` rebuilds the update-0 state from the checkpoint's config and
refuses a result that differs in one bit from what was saved (restore with the code that saved).

Table 1's runs (``table1_<recipe>/<run>/train/`` and ``.../adapt/``) are carried phase by
phase, as ``<run>.train.pt.gz`` and ``<run>.adapt.pt.gz``; an adaptation's checkpoint always as
it is (``--delta`` would rebuild its update 0 from the training phase's checkpoint).

``save`` prints each run's counters (updates, env steps, episodes, minutes, calls) for the
README's row, and refuses a checkpoint larger than ``--max-mb`` once compressed (a crafting run's 8.7 MB
is 5.1 MB compressed and does not belong in git history: finish those runs within a session;
a Q automaton's maze run with its replay buffer, 14 MB at 60k transitions, is 0.7 MB). ``restore`` leaves a run that
already has a checkpoint alone unless ``--force``. Save right after the runs wrote their
checkpoints, or stop the sweep first; a population's runs are copied from the checkpoints of
its state file's update (the previous ones where the process is between the two writes).
"""

from __future__ import annotations

import argparse
import gzip
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESUME = ROOT / "results" / "resume"
OUTPUTS = ROOT / "outputs" / "experiments"


# where a run keeps its checkpoints: its own folder (the figures' sweeps), Table 1's phases
PHASES = ("", "train", "adapt")


class CarryError(RuntimeError):
    pass


def _checkpoints(run: Path) -> list[tuple[str, Path]]:
    """``(phase, checkpoint.pt)`` of each phase of ``run`` that has one."""
    return [(ph, run / ph / "checkpoint.pt") for ph in PHASES
            if (run / ph / "checkpoint.pt").is_file()]  # fmt: skip


def _trained_in(run: Path) -> Path:
    """The folder of ``run``'s training checkpoints: ``train/`` for Table 1's runs."""
    return run / "train" if (run / "train").is_dir() else run


def _finished(runs: Path, state: Path) -> bool:
    """Whether every run of the population of ``state`` (``<arm>_population_seeds0-1-2.pt``)
    has its result file."""
    arm, _, seeds = state.stem.partition("_population_seeds")
    return all((runs / f"{arm}_seed{s}" / "result.json").is_file() for s in seeds.split("-"))


def _updates(checkpoint: Path) -> int | None:
    import torch

    try:
        return int(torch.load(checkpoint, weights_only=False, map_location="cpu")
                   ["counters"]["updates"])  # fmt: skip
    except Exception:  # missing, damaged or being replaced
        return None


def summary(checkpoint: Path) -> str:
    """A run's counters as ``results/resume/README.md`` quotes them: updates, env steps,
    episodes, minutes of training and calls (those the checkpoint holds)."""
    import torch

    c = torch.load(checkpoint, weights_only=False, map_location="cpu").get("counters", {})
    parts = [(f"{c['updates']:,} updates" if "updates" in c else None),
             (f"{c['frames'] / 1e6:.1f}M env steps" if "frames" in c else None),
             (f"{c['episodes'] / 1e6:.2f}M episodes" if "episodes" in c else None),
             (f"{float(c['elapsed']) / 60:.1f} min" if "elapsed" in c else None),
             (f"{c['calls']} calls" if "calls" in c else None)]  # fmt: skip
    return ", ".join(p for p in parts if p) or "no counters"


def _members(runs: Path, state: Path) -> dict[str, Path]:
    """The checkpoint of each unfinished run of the population of ``state`` that is from the
    state file's update: ``checkpoint.pt``, or ``checkpoint.prev.pt`` where the process wrote
    the runs' new checkpoints but not yet the state file (a population writes them in that
    order, so a running one can be copied at any moment)."""
    import torch

    arm, _, _ = state.stem.partition("_population_seeds")
    saved = torch.load(state, weights_only=False, map_location="cpu")
    out = {}
    for seed, want in zip(saved["seeds"], saved["updates"]):
        run = runs / f"{arm}_seed{seed}"
        if (run / "result.json").is_file():
            continue
        where = _trained_in(run)
        for ckpt in (where / "checkpoint.pt", where / "checkpoint.prev.pt"):
            if _updates(ckpt) == want:
                out[where / "checkpoint.pt"] = ckpt
                break
        else:
            raise CarryError(
                f"{str(state)!r} is from update {want} of {run.name}, and neither "
                f"{str(where / 'checkpoint.pt')!r} nor its previous checkpoint is: copy again "
                "after the population's next save"
            )
    return out


def _torch_bytes(obj) -> bytes:
    import io

    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def _pack(src: Path, delta: bool) -> bytes:
    """``src``'s bytes gzip-compressed; with ``delta``, its networks XOR their update-0
    values first (``carry_delta.py``)."""
    if not delta:
        return gzip.compress(src.read_bytes(), 6, mtime=0)
    import torch
    from carry_delta import DeltaError
    from carry_delta import delta as xor_delta

    try:
        packed = xor_delta(torch.load(src, weights_only=False, map_location="cpu"))
    except DeltaError as err:
        raise CarryError(f"{src}: --delta: {err}") from None
    return gzip.compress(_torch_bytes(packed), 6, mtime=0)


def _unpack(src: Path) -> bytes:
    """The checkpoint file that ``_pack`` packed into ``src``."""
    raw = gzip.decompress(src.read_bytes())
    if not src.name.endswith(".delta.pt.gz"):
        return raw
    import io

    import torch
    from carry_delta import DeltaError, undelta

    try:
        state = undelta(torch.load(io.BytesIO(raw), weights_only=False, map_location="cpu"))
    except DeltaError as err:
        raise CarryError(f"{src}: {err}") from None
    return _torch_bytes(state)


def save(runs: Path, max_mb: float = 2.0, dest: Path | None = None,
         delta: bool = False) -> list[Path]:  # fmt: skip
    """Copies ``runs``' unfinished runs (a checkpoint, no ``result.json``), its population
    state files and its manifest to ``dest`` (default ``results/resume/<runs.name>``).
    ``delta``: the runs' checkpoints as their difference from update 0 (``carry_delta.py``:
    a crafting run's untouched table rows compress away; restored with the same code)."""
    if not (runs / "manifest.json").is_file():
        raise CarryError(
            f"{str(runs)!r} is not a sweep folder of experiments.py (no manifest.json)"
        )
    todo = [(d, ph, ckpt) for d in sorted(runs.iterdir()) if d.is_dir()
            and not (d / "result.json").is_file() for ph, ckpt in _checkpoints(d)]  # fmt: skip
    states = [p for p in sorted(runs.glob("*_population_seeds*.pt")) if not _finished(runs, p)]
    member = {}
    for state in states:
        member.update(_members(runs, state))
    files = []
    for d, ph, ckpt in todo:
        xor = delta and ph != "adapt"
        name = f"{d.name}{'.' + ph if ph else ''}{'.delta' if xor else ''}.pt"
        files.append((member.get(ckpt, ckpt), name, xor))
    dest = RESUME / runs.name if dest is None else dest
    packed = [(src, name, _pack(src, xor)) for src, name, xor in files]
    packed += [(p, p.name, _pack(p, False)) for p in states]  # the worlds' state: as it is
    big = [f"{src} ({len(z) / 2**20:.1f} MB compressed)" for src, _, z in packed
           if len(z) > max_mb * 2**20]  # fmt: skip
    if big:
        raise CarryError(f"larger than --max-mb {max_mb:g}: {', '.join(big)}; nothing copied")
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.glob("*.pt*"):  # an earlier save's runs (since finished) do not linger
        old.unlink()
    out = [Path(shutil.copy2(runs / "manifest.json", dest / "manifest.json"))]
    for src, name, z in packed:
        (dest / f"{name}.gz").write_bytes(z)
        out.append(dest / f"{name}.gz")
        if "_population_" not in name:
            print(
                f"  {name.removesuffix('.pt').removesuffix('.delta')}: {summary(src)}; "
                f"{len(z) / 2**20:.2f} MB compressed{' (--delta)' if '.delta.' in name else ''}"
            )
    return out


def restore(saved: Path, force: bool = False, dest: Path | None = None) -> list[Path]:
    """Puts ``saved`` (a ``save`` folder) back into ``dest`` (default
    ``outputs/experiments/<saved.name>``)."""
    if not (saved / "manifest.json").is_file():
        raise CarryError(f"{str(saved)!r} holds no saved runs (no manifest.json)")
    dest = OUTPUTS / saved.name if dest is None else dest
    plan = [(saved / "manifest.json", dest / "manifest.json")]
    for f in sorted([*saved.glob("*.pt"), *saved.glob("*.pt.gz")]):
        name = f.name.removesuffix(".gz")
        if "_population_" in name:
            plan.append((f, dest / name))
        else:
            run, _, phase = name.removesuffix(".pt").removesuffix(".delta").partition(".")
            if phase not in PHASES:
                raise CarryError(f"{str(f)!r}: phase {phase!r}, expected one of {PHASES[1:]}")
            plan.append((f, dest / run / phase / "checkpoint.pt"))
    there = [str(t) for s, t in plan if t.suffix == ".pt" and t.exists()]
    if there and not force:
        raise CarryError(f"already there (--force replaces them): {', '.join(there)}")
    out = []
    for src, target in plan:
        target.parent.mkdir(parents=True, exist_ok=True)
        if src.suffix == ".gz":
            target.write_bytes(_unpack(src))
            out.append(target)
        else:
            out.append(Path(shutil.copy2(src, target)))
    return out


def main(argv: list[str] | None = None) -> list[Path]:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("action", choices=("save", "restore"))
    p.add_argument("folders", nargs="+", type=Path)
    p.add_argument("--max-mb", type=float, default=2.0)
    p.add_argument("--force", action="store_true")
    p.add_argument(
        "--delta",
        action="store_true",
        help="save each run's networks XOR their update-0 values (rebuilt from the "
        "checkpoint's config): a crafting run's untouched rows compress away",
    )
    args = p.parse_args(argv)
    out = []
    try:
        for folder in args.folders:
            done = (save(folder, args.max_mb, delta=args.delta) if args.action == "save"
                    else restore(folder, args.force))  # fmt: skip
            print(f"{args.action} {folder}: {len(done)} files")
            out += done
    except CarryError as err:
        raise SystemExit(f"carry_runs.py: error: {err}") from None
    return out


if __name__ == "__main__":
    main()
