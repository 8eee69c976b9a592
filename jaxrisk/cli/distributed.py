"""Joining a multi-process job with JAX's own runtime (``jax.distributed``).

The coordinator address, process count and process id come from the options, else from
``JAXRISK_COORDINATOR``, ``JAXRISK_NUM_PROCESSES`` and ``JAXRISK_PROCESS_ID``, else from
JAX's cluster detection (SLURM, Open MPI, Kubernetes with the ``kubernetes`` package, Cloud
TPU) when ``--distributed`` is given. On CPU the processes' collectives go over gloo, as
JAX documents for CPU. A process that is lost ends the others after
``--heartbeat-timeout`` seconds (JAX's coordination service); rerunning the same command
finishes the job without redoing what was done.
"""

import os
from collections.abc import Callable
from dataclasses import dataclass

from jaxrisk.cli.help import non_negative_int, positive_int

ENV = dict(
    coordinator="JAXRISK_COORDINATOR",
    num_processes="JAXRISK_NUM_PROCESSES",
    process_id="JAXRISK_PROCESS_ID",
)


@dataclass(frozen=True)
class Processes:
    """This process's place in the job: ``index`` of ``count``, and a barrier (None alone)."""

    index: int = 0
    count: int = 1
    sync: Callable[[str], None] | None = None


def add_options(p) -> None:
    g = p.add_argument_group(
        "several processes or hosts (jax.distributed)",
        "Each process scores every N-th recording of the manifest on its local devices; "
        "process 0 writes the merged table when all are done. Variables JAXRISK_COORDINATOR, "
        "JAXRISK_NUM_PROCESSES and JAXRISK_PROCESS_ID stand in for the options.",
    )
    g.add_argument(
        "--distributed",
        action="store_true",
        help="join a jax.distributed job (implied by the options below); what they leave "
        "out JAX detects from the cluster (SLURM, Open MPI, Kubernetes, Cloud TPU)",
    )
    g.add_argument("--coordinator", metavar="HOST:PORT", help="process 0's address and a port")
    g.add_argument("--num-processes", type=positive_int, metavar="N", help="processes in all")
    g.add_argument("--process-id", type=non_negative_int, metavar="I", help="0 … N−1")
    g.add_argument(
        "--heartbeat-timeout",
        type=positive_int,
        default=100,
        metavar="S",
        help="seconds without word from a process before the job is ended",
    )
    g.add_argument(
        "--init-timeout",
        type=positive_int,
        default=300,
        metavar="S",
        help="seconds to wait for every process to join",
    )


def _env_int(name: str) -> int | None:
    text = os.environ.get(name)
    if text in (None, ""):
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise ValueError(f"{name}={text!r}: expected an integer ≥ 0")
    return value


def join(args) -> Processes:
    """Initialise ``jax.distributed`` as the options ask (before anything else uses JAX)."""
    coordinator = args.coordinator or os.environ.get(ENV["coordinator"]) or None
    count = args.num_processes or _env_int(ENV["num_processes"])
    index = args.process_id if args.process_id is not None else _env_int(ENV["process_id"])
    if not (args.distributed or coordinator or count or index is not None):
        return Processes()
    if count is not None and index is not None and index >= count:
        raise ValueError(f"--process-id {index} is not below --num-processes {count}")
    if count == 0:
        raise ValueError("--num-processes must be ≥ 1")
    import jax
    from jax.experimental import multihost_utils

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(
            coordinator,
            count,
            index,
            initialization_timeout=args.init_timeout,
            heartbeat_timeout_seconds=args.heartbeat_timeout,
        )
    except (ValueError, RuntimeError) as err:
        raise ValueError(
            f"could not join the jax.distributed job (coordinator {coordinator or 'detected'}, "
            f"{count or 'detected'} processes, id {index if index is not None else 'detected'}"
            f"): {err}"
        ) from None
    return Processes(jax.process_index(), jax.process_count(), multihost_utils.sync_global_devices)
