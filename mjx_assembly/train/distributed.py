"""Data-parallel training over a device mesh: JAX's own SPMD, no home-made scheme.

    mesh = make_mesh(num_devices)                  # 1-D mesh, axis 'data'
    dist = make_sharded_train(config, env, mesh)   # jitted init / run_chunk with shardings
    state = dist.init(seed_key(config))
    state, metrics = dist.run_chunk(state)

What is sharded
    Everything batched by env is split over the 'data' axis along its env axis E: the env state
    (leading E), the exploration-noise state (leading E) and the replay ring buffer (``[T, E, ...]``,
    so each device holds all T slots of its E/N envs). Parameters, target parameters, optimizer
    states, the PRNG key and the counters are replicated. Which leaves carry E is decided per
    ``LearnerState`` field by ``ENV_AXES`` (an explicit mapping), each entry checked against the
    leaf's shape; a field that is not in the mapping (a new one) is sharded along its first axis
    of size ``num_envs`` if it has one (with a warning asking to add it to ``ENV_AXES``) and
    replicated otherwise. Under ``jit`` a sharding is only a layout: a wrong guess costs
    communication, never correctness.

How the chunk runs
    ``make_train``'s pure ``init`` / ``run_chunk`` are used unchanged and jitted with in/out
    shardings; XLA's SPMD partitioner (GSPMD) partitions the env step, the replay writes and the
    per-step sums (which become all-reduces of scalars). Random numbers drawn for all envs at once
    are partitioned by the partitionable threefry (JAX's default), so they equal the unsharded ones.

Why the replay *sampling* is a ``shard_map``
    The trainer samples ``batch_size`` uniform (slot, env) pairs from the whole buffer. Left to
    GSPMD, a gather at random env indices from an env-sharded buffer becomes a masked gather on
    every device followed by an all-reduce of the whole batch, and the batch comes out replicated:
    every device then runs the full update on the full batch (no update speed-up, batch-sized
    traffic per update). Instead each device samples ``batch_size / N`` transitions from its own
    shard (``shard_map``, no communication; its key is ``fold_in(key, device index)``) and the
    batch comes out sharded along B. The update that follows is left to GSPMD: with the batch
    sharded and the parameters replicated, each device computes the loss and gradients of its
    part of the batch and XLA inserts the all-reduce that forms the gradient *mean* over the
    global batch, so the optimizer steps are identical (replicated) on all devices.

What the global batch means
    ``config.batch_size`` stays the number of transitions per gradient update over all devices
    (the global batch): N devices draw ``batch_size / N`` each from their own ``num_envs / N``
    envs, so the update is exactly the single-device update on the concatenated batch. Every
    stored transition has the same chance to be drawn as in single-device uniform sampling; the draw is
    stratified by env shard (each shard contributes exactly B/N) instead of i.i.d. over all
    envs. With one device nothing changes: the same key and the same ``replay.sample`` call, so
    one device gives the same results as ``jax.jit(run_chunk)``. For a single-device
    reference of an N-device run, ``sample_shards=N`` on a 1-device mesh draws the same
    stratified batch without ``shard_map`` (what the equality test compares against).

The sampling hook
    The sharded sampler reaches the trainer through ``make_train(..., sample_fn=)``.

Constraints
    ``num_envs`` and ``batch_size`` must divide by the device count (``check_divisible``).
    Multi-host: ``maybe_initialize_distributed()`` calls ``jax.distributed.initialize()`` when the
    environment describes a multi-process job; the mesh then spans ``jax.devices()`` of all hosts.
    (Written for it, not tested on several hosts.)
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import AxisType, Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from mjx_assembly.agents import replay
from mjx_assembly.train.trainer import make_train

DATA = "data"

# LearnerState field -> its env axis E (counted after the seed axis of num_seeds > 1), or None:
# replicated. Leaves of a mapped field whose shape has no num_envs at that axis (the replay's
# insert_pos and size) are replicated.
ENV_AXES: dict[str, int | None] = {
    "env_state": 0,
    "noise_state": 0,
    "replay": 1,
    "actor": None,
    "actor_average": None,
    "global_critic": None,
    "local_critic": None,
    "key": None,
    "counters": None,
}


class DistributedError(ValueError):
    """A device count that does not fit the run (raised before anything compiles)."""


# --- devices and mesh ---------------------------------------------------------------------------

_MULTI_HOST_VARS = ("JAX_COORDINATOR_ADDRESS", "COORDINATOR_ADDRESS")


def multi_host_requested(environ=None) -> bool:
    """Whether the environment describes a multi-process job (explicit JAX vars, Slurm, Open MPI)."""
    env = os.environ if environ is None else environ
    if any(env.get(k) for k in _MULTI_HOST_VARS):
        return True
    for count in ("SLURM_NTASKS", "OMPI_COMM_WORLD_SIZE", "PMI_SIZE"):
        try:
            if int(env.get(count, "1")) > 1:
                return True
        except ValueError:
            pass
    return False


def maybe_initialize_distributed() -> bool:
    """``jax.distributed.initialize()`` if the environment asks for a multi-process job; else nothing.

    Call before anything touches a JAX backend. Explicit settings: JAX_COORDINATOR_ADDRESS
    (host:port of process 0), JAX_NUM_PROCESSES, JAX_PROCESS_ID; Slurm and Open MPI are detected by
    JAX itself.
    """
    if not multi_host_requested():
        return False
    kwargs = {}
    if os.environ.get("COORDINATOR_ADDRESS") and not os.environ.get("JAX_COORDINATOR_ADDRESS"):
        kwargs["coordinator_address"] = os.environ["COORDINATOR_ADDRESS"]
    if os.environ.get("JAX_NUM_PROCESSES"):
        kwargs["num_processes"] = int(os.environ["JAX_NUM_PROCESSES"])
    if os.environ.get("JAX_PROCESS_ID"):
        kwargs["process_id"] = int(os.environ["JAX_PROCESS_ID"])
    jax.distributed.initialize(**kwargs)
    return True


def check_devices(num_devices: int | None, num_envs: int, batch_size: int) -> int:
    """The device count to use (None: all), or DistributedError saying what does not fit."""
    available = jax.device_count()
    n = available if num_devices is None else num_devices
    if not isinstance(n, int) or n < 1:
        raise DistributedError(f"--devices must be an integer >= 1, got {num_devices!r}")
    if n > available:
        raise DistributedError(f"--devices {n}: only {available} {jax.default_backend()} device(s) "
                               "available")
    if jax.process_count() > 1 and n != available:
        raise DistributedError(f"--devices {n}: a multi-host run uses all {available} devices")
    check_divisible(num_envs, batch_size, n)
    return n


def check_divisible(num_envs: int, batch_size: int, num_devices: int) -> None:
    if num_envs % num_devices:
        raise DistributedError(f"--devices {num_devices}: num_envs ({num_envs}) must be divisible by "
                               f"the number of devices ({num_devices})")
    if batch_size % num_devices:
        raise DistributedError(f"--devices {num_devices}: batch_size ({batch_size}) must be divisible "
                               f"by the number of devices ({num_devices})")


def make_mesh(num_devices: int | None = None, devices=None) -> Mesh:
    """A 1-D mesh with axis 'data' over the first ``num_devices`` of ``devices`` (default all)."""
    devices = list(jax.devices() if devices is None else devices)
    n = len(devices) if num_devices is None else num_devices
    if not 1 <= n <= len(devices):
        raise DistributedError(f"--devices {n}: {len(devices)} device(s) available")
    return Mesh(np.asarray(devices[:n]), (DATA,), axis_types=(AxisType.Auto,))


# --- which leaves carry the env axis -----------------------------------------------------------

def _fields(state) -> dict[str, Any] | None:
    if hasattr(state, "_asdict"):
        return dict(state._asdict())
    if dataclasses.is_dataclass(state):
        return {f.name: getattr(state, f.name) for f in dataclasses.fields(state)}
    return None


def env_axes(state, num_envs: int, num_seeds: int = 1) -> Any:
    """Pytree like ``state`` (leaves may be ShapeDtypeStructs): each leaf's env axis, or None."""
    lead = 1 if num_seeds > 1 else 0

    def mapped(axis: int | None):
        def one(x):
            if axis is None:
                return None
            a = lead + axis
            return a if len(x.shape) > a and x.shape[a] == num_envs else None
        return one

    def guessed(name: str):
        def one(x):
            for a in range(lead, len(x.shape)):
                if x.shape[a] == num_envs:
                    if name not in _warned:
                        _warned.add(name)
                        warnings.warn(f"distributed: LearnerState field {name!r} is not in ENV_AXES; "
                                      f"sharding a leaf along axis {a - lead} (size num_envs). Add it "
                                      "to mjx_assembly.train.distributed.ENV_AXES.", stacklevel=3)
                    return a
            return None
        return one

    fields = _fields(state)
    if fields is None:  # not a NamedTuple/dataclass: guess everywhere
        return jax.tree.map(guessed("<state>"), state)
    out = {name: jax.tree.map(mapped(ENV_AXES[name]) if name in ENV_AXES else guessed(name), value)
           for name, value in fields.items()}
    return type(state)(**out)


_warned: set[str] = set()


def _spec(ndim: int, axis: int | None) -> P:  # ndim: for the reader; P pads the rest with None
    if axis is None:
        return P()
    return P(*([None] * axis + [DATA]))


def state_shardings(abstract_state, mesh: Mesh, num_envs: int, num_seeds: int = 1):
    """NamedShardings for every leaf of the learner state: env axis over 'data', the rest replicated."""
    axes = env_axes(abstract_state, num_envs, num_seeds)
    # None is an empty pytree to jax.tree.map; map over the state's leaves with the axes flattened.
    leaves, treedef = jax.tree.flatten(abstract_state)
    axis_leaves = treedef.flatten_up_to(axes)
    return treedef.unflatten([NamedSharding(mesh, _spec(len(x.shape), a))
                              for x, a in zip(leaves, axis_leaves)])


# --- the sampler --------------------------------------------------------------------------------

def make_sampler(mesh: Mesh, num_shards: int | None = None) -> Callable:
    """A drop-in for ``replay.sample``: each of ``num_shards`` env shards draws B / num_shards.

    ``num_shards`` defaults to the mesh size. On a multi-device mesh it must equal the mesh size and
    the draw runs in ``shard_map`` (each device on its own replay shard); on a 1-device mesh any
    ``num_shards`` is computed with a ``vmap`` over env blocks, giving the same batch (the
    single-device reference of an N-device run).
    """
    original = replay.sample
    n = mesh.size if num_shards is None else num_shards
    if mesh.size > 1 and n != mesh.size:
        raise DistributedError(f"sample_shards ({n}) must equal the mesh size ({mesh.size})")

    def local_sample(rb, key, shard, batch_size, gamma, n_step):
        return original(rb, jax.random.fold_in(key, shard), batch_size, gamma, n_step)

    def sample(state, key, batch_size, gamma, n_step=1):
        num_envs = state.data.reward.shape[1]
        if n == 1:
            return original(state, key, batch_size, gamma, n_step)
        if batch_size % n or num_envs % n:
            warnings.warn(f"distributed: a replay sample of {batch_size} from {num_envs} envs does not "
                          f"split over {n} shards; sampling it globally (GSPMD gather)", stacklevel=2)
            return original(state, key, batch_size, gamma, n_step)
        local_b = batch_size // n
        # Leaves [T, E, ...] carry the env axis 1; scalars (insert_pos, size) are shared.
        axes = jax.tree.map(lambda x: 1 if x.ndim >= 2 and x.shape[1] == num_envs else None, state)
        leaves, treedef = jax.tree.flatten(state)
        axis_leaves = treedef.flatten_up_to(axes)
        if mesh.size == 1:  # n virtual shards on one device
            def block(x, a):
                if a is None:
                    return jnp.broadcast_to(x, (n,) + x.shape)
                x = x.reshape(x.shape[:1] + (n, num_envs // n) + x.shape[2:])
                return jnp.moveaxis(x, 1, 0)
            blocks = treedef.unflatten([block(x, a) for x, a in zip(leaves, axis_leaves)])
            batch = jax.vmap(lambda rb, i: local_sample(rb, key, i, local_b, gamma, n_step))(
                blocks, jnp.arange(n))
            return jax.tree.map(lambda x: x.reshape((batch_size,) + x.shape[2:]), batch)
        in_spec = treedef.unflatten([_spec(x.ndim, a) for x, a in zip(leaves, axis_leaves)])

        def per_device(rb, key):
            return local_sample(rb, key, jax.lax.axis_index(DATA), local_b, gamma, n_step)

        return jax.shard_map(per_device, mesh=mesh, in_specs=(in_spec, P()), out_specs=P(DATA))(
            state, key)

    return sample


# --- the sharded trainer ------------------------------------------------------------------------

@dataclasses.dataclass
class ShardedTrain:
    """Jitted ``init(key)`` and ``run_chunk(state)`` with the shardings of ``mesh``."""

    mesh: Mesh
    init: Callable            # jitted, out_shardings = state shardings
    run_chunk: Callable       # jitted, state in and out with the state shardings, metrics replicated
    shardings: Any            # NamedSharding pytree of the learner state
    abstract: Any             # ShapeDtypeStructs of the learner state, with shardings (for restore)
    sample_shards: int

    def abstract_state(self, key=None):
        """Target structure for ``Checkpointer.restore``: restores onto this mesh, whatever the
        device count the checkpoint was saved from."""
        return self.abstract

    def place(self, state):
        """Put a learner state (e.g. restored elsewhere) onto this mesh."""
        return jax.device_put(state, self.shardings)


def make_sharded_train(config, env, mesh: Mesh | None = None, sample_shards: int | None = None,
                       donate: bool = False) -> ShardedTrain:
    """``make_train(config, env)`` jitted over ``mesh`` (default: all devices).

    ``sample_shards`` (default: the mesh size) only matters on a 1-device mesh, where it gives the
    single-device reference of an N-device run. ``donate`` donates the state buffers to
    ``run_chunk`` (halves peak memory of a large replay; the caller must not reuse the input).
    """
    mesh = make_mesh() if mesh is None else mesh
    check_divisible(config.num_envs, config.batch_size, mesh.size)
    sampler = make_sampler(mesh, sample_shards)
    init, run_chunk = make_train(config, env, sample_fn=sampler)
    key = jax.random.PRNGKey(0)
    abstract = jax.eval_shape(init, key)
    shardings = state_shardings(abstract, mesh, config.num_envs, config.num_seeds)
    replicated = NamedSharding(mesh, P())
    options = env.compiler_options
    init_j = jax.jit(init, in_shardings=replicated, out_shardings=shardings, compiler_options=options)
    run_j = jax.jit(run_chunk, in_shardings=(shardings,), out_shardings=(shardings, replicated),
                    donate_argnums=(0,) if donate else (), compiler_options=options)
    abstract_sh = jax.tree.map(lambda a, s: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=s),
                               abstract, shardings)
    return ShardedTrain(mesh=mesh, init=init_j, run_chunk=run_j, shardings=shardings,
                        abstract=abstract_sh,
                        sample_shards=mesh.size if sample_shards is None else sample_shards)


def describe(train: ShardedTrain) -> str:
    """One line: devices and how much of the learner state is sharded (bytes)."""
    sharded = total = 0
    for a, s in zip(jax.tree.leaves(train.abstract), jax.tree.leaves(train.shardings)):
        b = int(np.prod(a.shape)) * np.dtype(a.dtype).itemsize
        total += b
        if any(p is not None for p in s.spec):
            sharded += b
    def size(b: int) -> str:
        return next(f"{b / 2**p:.1f} {u}" for p, u in ((30, "GiB"), (20, "MiB"), (10, "KiB"), (0, "B"))
                    if b >= 2**p or p == 0)

    return (f"{train.mesh.size} device(s) ({jax.default_backend()}), mesh axis '{DATA}'; "
            f"{size(sharded)} of {size(total)} of learner state sharded by env "
            f"(per device: {size(sharded // train.mesh.size + total - sharded)})")
