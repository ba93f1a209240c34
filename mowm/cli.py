"""``mowm <command> --params params.yaml [--params overlay.yaml] ...``: one subcommand per stage.

Each stage module exposes ``register(subparsers)`` that adds its subcommand with a ``func``;
the function receives the parsed arguments and the loaded :class:`~mowm.config.Params`. A stage
command runs with ``base.threads`` torch threads, or its section's own (:func:`command_threads`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
from collections.abc import Callable

from mowm.config import Params, ParamsError, load_params
from mowm.registry import import_plugins

COMMAND_MODULES = (
    "mowm.data.generate",
    "mowm.agilex.generate",
    "mowm.agilex.rollout",
    "mowm.data.preprocess",
    "mowm.encoders.embed",
    "mowm.encoders.pretrain",
    "mowm.encoders.cache",
    "mowm.world_models.train_latent",
    "mowm.world_models.train_decoder",
    "mowm.policy.features",
    "mowm.policy.train",
    "mowm.world_models.train_pixel",
    "mowm.world_models.visualize_pixel",
    "mowm.sim.report",
    "mowm.eval.rollout",
    "mowm.eval.seeded",
    "mowm.eval.tasks",
    "mowm.report.render",
    "mowm.bench",
    "mowm.ui",
)
# commands that keep torch's default threads: bench measures what OMP_NUM_THREADS gives it
UNPINNED = ("bench", "ui")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mowm", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    import_plugins(COMMAND_MODULES, "command")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def add_params_arg(p: argparse.ArgumentParser) -> None:
    """The ``--params`` option every subcommand takes (repeatable, merged left to right)."""
    p.add_argument("--params", action="append", default=None, metavar="YAML",
                   help="params.yaml, then overlays (default: params.yaml)")


def add_stage_parser(subparsers: argparse._SubParsersAction, name: str, help: str,
                     func: Callable[[argparse.Namespace, Params], int]
                     ) -> argparse.ArgumentParser:
    """Subcommand ``name`` of a stage: ``--params`` (:func:`add_params_arg`), ``--no-progress``
    and ``func(args, params)`` as what it runs; returns the parser for further options."""
    p = subparsers.add_parser(name, help=help)
    add_params_arg(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=func)
    return p


def add_generate_parser(subparsers: argparse._SubParsersAction, name: str, help: str,
                        section: str, generate: Callable[..., object]) -> None:
    """Subcommand ``name`` of a data generator: :func:`add_stage_parser` plus ``--root`` and
    ``--workers`` (defaults: ``<section>.root`` / ``<section>.workers``); it runs
    ``generate(params, root=, workers=, progress=)`` and exits 0."""
    def run(args: argparse.Namespace, params: Params) -> int:
        generate(params, root=args.root, workers=args.workers, progress=not args.no_progress)
        return 0

    p = add_stage_parser(subparsers, name, help, run)
    p.add_argument("--root", default=None, help=f"dataset root (default: {section}.root)")
    p.add_argument("--workers", type=int, default=None,
                   help=f"processes (default: {section}.workers)")


def pin_threads(threads: int | None) -> None:
    """Run torch ops of this process on ``threads`` CPU threads (None: torch's default)."""
    if threads is not None:
        import torch

        torch.set_num_threads(threads)


def command_threads(command: str, params: Params) -> int | None:
    """The torch threads of stage ``command``: its section's own ``threads`` where it has one
    (``train-policy``: policy.threads; the evaluations and ``sim report``: eval.threads,
    eval_tasks.threads), else ``base.threads``. Snakemake's rules schedule the same count
    (workflow/rules/common.smk)."""
    own = {"train-policy": params.policy.threads, "eval": params.eval.threads,
           "rollout-policy": params.eval.threads, "sim": params.eval.threads,
           "eval-tasks": params.eval_tasks.threads}.get(command)
    return own if own is not None else params.base.threads


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        params = load_params(*(args.params or ["params.yaml"]))
    except ParamsError as e:
        print(f"mowm: error: {e}", file=sys.stderr)
        return 2
    if args.command not in UNPINNED:
        pin_threads(command_threads(args.command, params))
    quiet: contextlib.AbstractContextManager[object] = contextlib.nullcontext()
    if "RANK" in os.environ:  # under torchrun rank 0 reports; the others' stdout is its copy
        from mowm.train.distributed import launch_rank

        if launch_rank() != 0:
            quiet = contextlib.redirect_stdout(open(os.devnull, "w"))  # noqa: SIM115
    try:
        with quiet:
            return int(args.func(args, params) or 0)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"mowm: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
