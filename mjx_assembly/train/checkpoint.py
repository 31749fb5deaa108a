"""Every orbax call of the package: checkpoints of the whole learner state with the run's config
as JSON (train.py's save and ``--resume``), and the actor alone (evaluation's restore, export).

A checkpoint holds everything in ``LearnerState`` (online and target parameters, optimizer states,
replay buffer, env states, RNG, counters), so a restored run continues bit-for-bit where it
stopped. The step number of a checkpoint is the number of chunks run. Restoring needs the target
structure, which is ``jax.eval_shape(init, key)``: nothing is computed or compiled for it.

Every checkpoint's ``meta`` item holds a checksum of each array (``digests``), computed on the
device at save time and compared on restore, because orbax reads back bytes overwritten in place
without complaint. A step that fails to read, fails its checksums or holds non-finite network
parameters raises :class:`CheckpointError`; ``restore_latest_intact`` then falls back to the newest
step that passes.
"""

from __future__ import annotations

import logging
import os
import shutil
import sys
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from mjx_assembly.agents.types import LearnerState

# Subtrees of the learner state that hold network parameters and optimizer moments: these must be
# finite in a checkpoint worth resuming (the replay and env states may hold NaN legitimately).
NETWORK_PREFIXES = ("actor/", "actor_average/", "global_critic/", "local_critic/")


class CheckpointError(Exception):
    """A checkpoint step that cannot be used (unreadable, damaged or non-finite): one line."""


class Checkpointer:
    """Save every ``every`` chunks into ``directory``, keeping the newest ``keep``."""

    def __init__(self, directory: str, every: int, keep: int):
        self.every = every
        self.directory = os.path.abspath(directory)
        self._options = ocp.CheckpointManagerOptions(max_to_keep=keep, create=True)
        self.manager = ocp.CheckpointManager(self.directory, options=self._options)

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def all_steps(self) -> list[int]:
        return list(self.manager.all_steps())

    def should_save(self, chunk: int) -> bool:
        return chunk % self.every == 0

    def save(self, chunk: int, state: LearnerState, config: dict, meta: dict | None = None,
             force: bool = False) -> bool:
        """Save ``state`` as step ``chunk`` (asynchronous; ``wait`` or ``close`` to finish)."""
        if not (force or self.should_save(chunk)) or chunk in self.all_steps():
            return False
        stripped = _strip_empty(state)
        args = ocp.args.Composite(state=ocp.args.StandardSave(stripped),
                                  config=ocp.args.JsonSave(config),
                                  meta=ocp.args.JsonSave({**(meta or {}), "digests": digests(stripped)}))
        return bool(self.manager.save(chunk, args=args, force=True))

    def restore(self, abstract_state: Any, step: int | None = None) -> tuple[LearnerState, dict, dict]:
        """(state, config dict, meta dict) of checkpoint ``step`` (default: the latest), checked
        against its checksums; :class:`CheckpointError` for a step that fails."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise CheckpointError("no checkpoint to restore")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, abstract_state)
        quiet_closed_loop_callbacks()
        try:
            out = self.manager.restore(step, args=ocp.args.Composite(
                state=ocp.args.StandardRestore(_strip_empty(abstract)), config=ocp.args.JsonRestore(),
                meta=ocp.args.JsonRestore()))
        except Exception as e:  # orbax and tensorstore raise many kinds; all mean unreadable
            raise CheckpointError(f"checkpoint step {step} is unreadable ({one_line(e)})") from None
        if not isinstance(out["meta"], dict):
            raise CheckpointError(f"checkpoint step {step} has no meta record")
        verify(step, out["state"], out["meta"], NETWORK_PREFIXES)
        return _refill_empty(abstract, out["state"]), out["config"], out["meta"]

    def restore_latest_intact(self, abstract_state: Any, warn: Callable[[str], None],
                              set_aside: str | None = None) -> tuple[LearnerState, dict, dict]:
        """``restore`` of the newest step that passes, calling ``warn`` with one line for each
        newer step that does not. With ``set_aside`` (a directory), failed steps are moved there
        rather than left in place, so that the continued run can save those step numbers again
        and the newest-``keep`` rotation does not count them; nothing is deleted."""
        steps = sorted(self.all_steps(), reverse=True)
        if not steps:
            raise CheckpointError("no checkpoint yet (the run stopped before its first save)")
        failed = []
        for step in steps:
            try:
                out = self.restore(abstract_state, step)
            except CheckpointError as e:
                failed.append((step, str(e)))
                continue
            if failed and set_aside:
                self._set_aside([s for s, _ in failed], set_aside)
            for _, reason in failed:
                warn(f"{reason}; using step {step} instead"
                     + (f" (the failed step is kept in {set_aside})" if set_aside else ""))
            return out
        for _, reason in failed:
            warn(reason)
        raise CheckpointError(f"no intact checkpoint (steps {', '.join(map(str, steps))} all failed)")

    def _set_aside(self, steps: list[int], where: str) -> None:
        self.manager.close()
        os.makedirs(where, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        for step in steps:
            shutil.move(os.path.join(self.directory, str(step)), os.path.join(where, f"{step}_{stamp}"))
        self.manager = ocp.CheckpointManager(self.directory, options=self._options)

    def wait(self) -> None:
        self.manager.wait_until_finished()

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()


# --- checksums -------------------------------------------------------------------------------------

def _leaf_name(path) -> str:
    return "/".join(str(getattr(k, "name", getattr(k, "key", getattr(k, "idx", k)))) for k in path)


def _words(x: jax.Array) -> jax.Array:
    """The bits of ``x`` as a flat uint32 vector (narrower types widened, wider ones split)."""
    if x.dtype == jnp.bool_:
        x = x.astype(jnp.uint8)
    bits = x.dtype.itemsize * 8
    if bits < 32:
        return jax.lax.bitcast_convert_type(x, jnp.dtype(f"uint{bits}")).astype(jnp.uint32).ravel()
    return jax.lax.bitcast_convert_type(x, jnp.uint32).ravel()


@jax.jit
def _digest_leaves(leaves: list[jax.Array]) -> tuple[list[jax.Array], list[jax.Array]]:
    # Two position-weighted sums of the words modulo 2^32: exact integer arithmetic, so the result
    # does not depend on the reduction order or on how the array is sharded; any change of one word
    # changes the first sum (its weight is odd, hence invertible).
    sums, finite = [], []
    for x in leaves:
        w = _words(x)
        i = jnp.arange(w.shape[0], dtype=jnp.uint32)
        a = jnp.sum(w * (i * jnp.uint32(2654435761) | jnp.uint32(1)))
        b = jnp.sum(((w ^ (w >> 15)) * jnp.uint32(0x2C1B3C6D)) * (i + jnp.uint32(1)))
        sums.append(jnp.stack([a, b]))
        finite.append(jnp.all(jnp.isfinite(x)) if jnp.issubdtype(x.dtype, jnp.inexact)
                      else jnp.bool_(True))
    return sums, finite


def _digest_tree(tree: Any) -> tuple[dict[str, str], dict[str, bool]]:
    flat = jax.tree_util.tree_flatten_with_path(tree)[0]
    if not flat:
        return {}, {}
    names = [_leaf_name(p) for p, _ in flat]
    sums, finite = jax.device_get(_digest_leaves([jnp.asarray(x) for _, x in flat]))
    return ({n: f"{int(s[0]):08x}{int(s[1]):08x}" for n, s in zip(names, sums)},
            {n: bool(f) for n, f in zip(names, finite)})


def digests(tree: Any) -> dict[str, str]:
    """A checksum per array of ``tree``, keyed by its path (``actor/params/...``)."""
    return _digest_tree(tree)[0]


def verify(step: int, tree: Any, meta: dict, finite_prefixes: tuple[str, ...] = NETWORK_PREFIXES,
           allow_nonfinite: bool = False) -> None:
    """Raise :class:`CheckpointError` if a restored ``tree`` does not match the checksums in its
    step's ``meta`` (every array it holds: a partial restore checks its part), or if one of its
    arrays under ``finite_prefixes`` holds NaN or inf (unless ``allow_nonfinite``). A checkpoint
    saved before checksums existed has no ``digests`` and is only checked for finiteness."""
    got, finite = _digest_tree(tree)
    stored = meta.get("digests")
    if stored is not None:
        for name, value in got.items():
            if stored.get(name) != value:
                raise CheckpointError(f"checkpoint step {step} is damaged: {name} does not match "
                                      f"its checksum")
    bad = [n for n, ok in finite.items() if not ok and n.startswith(finite_prefixes)]
    if bad and not allow_nonfinite:
        raise CheckpointError(f"checkpoint step {step} holds non-finite parameters ({bad[0]}"
                              + (f" and {len(bad) - 1} more" if len(bad) > 1 else "") + ")")


def quiet_closed_loop_callbacks() -> None:
    """Drop the reports of reads left behind by a failed restore.

    When one array of a damaged step fails, orbax closes its event loop while TensorStore still
    completes the other reads, and abandons their coroutines; each completion and each collected
    coroutine reports an unraisable exception with a traceback (hundreds of them), burying the one
    line that says which step failed. Other unraisable exceptions go to the previous hook.
    Idempotent.
    """
    previous = sys.unraisablehook
    if getattr(previous, "_drops_closed_loop", False):
        return

    def hook(unraisable) -> None:
        value = unraisable.exc_value
        if isinstance(value, RuntimeError) and str(value) == "Event loop is closed":
            return
        code = getattr(unraisable.object, "cr_code", None)  # orbax's abandoned read coroutines
        if code is not None and f"{os.sep}orbax{os.sep}" in code.co_filename:
            return
        previous(unraisable)

    hook._drops_closed_loop = True
    sys.unraisablehook = hook
    # The same abandoned reads, when their futures are collected, reach asyncio's exception
    # handler instead, which logs each with its TensorStore spec; when depends on the collector.
    logging.getLogger("asyncio").addFilter(_drop_abandoned_tensorstore_reads)


def _drop_abandoned_tensorstore_reads(record: logging.LogRecord) -> bool:
    """A logging filter: False for asyncio's report of a TensorStore read that nobody awaited
    ("Future exception was never retrieved", "Task exception was never retrieved" for orbax's
    read coroutines, or a failed callback): the error carries a TensorStore spec; the restore that
    abandoned the read has already failed with one line of its own."""
    value = record.exc_info[1] if record.exc_info else None
    return not (value is not None and "tensorstore_spec" in str(value))


def one_line(e: BaseException) -> str:
    """An exception as one line of at most 300 characters."""
    text = " ".join(str(e).split())
    return (text[:300] + "...") if len(text) > 300 else text or type(e).__name__


# Orbax refuses zero-size arrays, and mjx.Data has some (e.g. ``act`` for a model without
# activation states). They carry no data: save None in their place and rebuild them from the
# target structure on restore.

def _strip_empty(tree: Any) -> Any:
    return jax.tree.map(lambda x: None if x.size == 0 else x, tree)


def _refill_empty(abstract: Any, restored: Any) -> Any:
    # None counts as a leaf on both sides: the state may hold None fields of its own (e.g. a
    # Transition's optional expert_action), which come back as None too.
    leaves, treedef = jax.tree.flatten(abstract, is_leaf=lambda x: x is None)
    got = jax.tree.leaves(restored, is_leaf=lambda x: x is None)
    if len(got) != len(leaves):
        raise ValueError("restored checkpoint does not match the learner state's structure")
    return treedef.unflatten([jnp.zeros(a.shape, a.dtype) if a is not None and a.size == 0 else r
                              for a, r in zip(leaves, got)])


# --- actor only: what evaluation reads and what an exported policy holds ------------------------------

def checkpoint_steps(directory: str) -> list[int]:
    """The step numbers saved in a checkpoint directory (``RUN_DIR/checkpoints``), oldest first."""
    manager = ocp.CheckpointManager(os.path.abspath(directory))
    try:
        return sorted(manager.all_steps())
    finally:
        manager.close()


def restore_actor(directory: str, step: int, abstract_params: Any, allow_nonfinite: bool,
                  warn: Callable[[str], None], average: bool = False) -> Any:
    """The actor's parameters of one step (numpy), checked against the step's checksums: the online
    ones (``actor/params``), or with ``average`` the slow average (``actor_average``) of a run
    trained with ``actor_average_rate > 0``.

    Only that part is read (a partial restore), so a GPU run's replay buffer and env states never
    have to fit in memory, and it comes back as numpy whatever device layout it was saved from.
    :class:`CheckpointError` if the step fails; with ``allow_nonfinite`` non-finite parameters only
    ``warn``."""
    item = {"actor_average": abstract_params} if average else {"actor": {"params": abstract_params}}
    restore_args = jax.tree.map(lambda _: ocp.RestoreArgs(restore_type=np.ndarray), item)
    # A policy exported before checksums existed, or one of the shipped ones, has no meta item.
    with_meta = os.path.isdir(os.path.join(directory, str(step), "meta"))
    items = {"state": ocp.args.PyTreeRestore(item=item, restore_args=restore_args, partial_restore=True)}
    if with_meta:
        items["meta"] = ocp.args.JsonRestore()
    quiet_closed_loop_callbacks()
    manager = ocp.CheckpointManager(os.path.abspath(directory))
    try:
        out = manager.restore(step, args=ocp.args.Composite(**items))
    except Exception as e:  # orbax raises many kinds; all mean "not this policy"
        raise CheckpointError(f"step {step}: cannot restore the actor ({one_line(e)})") from None
    finally:
        manager.close()
    meta = out["meta"] if with_meta else {}
    if not isinstance(meta, dict):
        raise CheckpointError(f"step {step}: unreadable meta record")
    try:
        verify(step, out["state"], meta, finite_prefixes=("actor/", "actor_average/"))
    except CheckpointError as e:
        if not (allow_nonfinite and "non-finite" in str(e)):
            raise
        warn(f"{e}: evaluating it as asked (its non-finite actions count as nan_action)")
    return out["state"]["actor_average"] if average else out["state"]["actor"]["params"]


def save_actor(directory: str, step: int, actor_params: Any, keep: int | None = 1) -> None:
    """Save the actor's parameters alone as checkpoint ``step`` of ``directory`` (with checksums):
    what :func:`restore_actor` reads, in kilobytes instead of the whole learner state. ``keep``:
    the newest steps left in ``directory`` (None: all of them)."""
    manager = ocp.CheckpointManager(os.path.abspath(directory),
                                    options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True))
    tree = {"actor": {"params": jax.tree.map(np.asarray, actor_params)}}
    if step in manager.all_steps():  # a resumed run recomputes the chunks after its checkpoint
        manager.delete(step)
    manager.save(step, args=ocp.args.Composite(
        state=ocp.args.StandardSave(tree), meta=ocp.args.JsonSave({"digests": digests(tree)})),
        force=True)
    manager.wait_until_finished()
    manager.close()
