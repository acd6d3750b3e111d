"""Several runs that differ only in their seed, trained in one process: a batch of seeds.

At the study's sizes a PPO update is thousands of minibatch steps on 64-unit networks, each
costing more in per-call overhead than in arithmetic, and S seeds trained apart pay it S times.
:func:`train_seed_batch` trains S runs of one config (its seeds aside) in lockstep, each as
:func:`~safecl.training.train.train` trains it alone (its own run folder, envs, normaliser, RNG
streams, EWC memory, Lagrange multiplier, snapshots and checkpoints), except that the epoch's
update runs for all of them in one call per minibatch step
(:meth:`safecl.fast.seeds.SeedBatch.update`) and each step of their envs is acted on by one
policy forward for all (:class:`~safecl.fast.networks.FusedSeeds`): per epoch, the runs collect
their experience step by step together (each run's own normaliser, generator, envs and buffer:
:meth:`~safecl.training.rollout.Collector.observe`, one forward, then each
:meth:`~safecl.training.rollout.Collector.act`), the batch updates, every run finishes its epoch
(Fisher, evaluation, log row; :meth:`_Run.finish <safecl.training.train._Run.finish>`) and saves
what is due.

What a batched run is: the same run. Its config hash is its own (batching is how it was
computed, like the CPU it ran on) and its sittings record the batch's seeds
(:func:`~safecl.runfolder.new_sitting`). With the eager fast backend (``compute_backend="fast"``)
on one torch thread, as the grid's workers run, a seed's update inside a batch is bit for bit the
update it takes alone (``tests/training/test_seed_batch.py`` holds the logs of a batch equal to
those of its runs trained apart), so neither a batch's makeup nor a resume changes a run. Runs
that resume at different epochs (one trained further alone, say) train one by one, or in smaller
batches, until they meet; a seed whose update blows up fails alone (its last good checkpoint
kept) while the others resume from theirs and go on. Compiled (``"compiled"``: the batch is
another graph, fused differently) or on several threads, a batched seed's update agrees with its
single run's to float rounding (``tests/fast/test_seeds.py``), and a run's trajectory then
depends on the batch it trained in as it depends on the CPU; its checkpoints are written in two
phases (:mod:`safecl.runfolder.staging`), so a batch killed at any moment resumes together and
reproduces the uninterrupted batch exactly.

Which algorithms can be batched is a fact of the registry (``Algorithm.seed_batched``: the PPO
family, whose fast variants share :class:`~safecl.fast.ppo.FastPPO`'s passes); CPO's trust-region
step is not batched, and a grid trains such runs one per process (:func:`seed_batch_refusal`).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from safecl import columns as C
from safecl.agents import UpdateProgress
from safecl.algorithms import get_algorithm
from safecl.config import TrainConfig
from safecl.runfolder import (
    FolderLock,
    check_out_path,
    commit_staged_checkpoints,
    open_run,
    run_config_document,
    run_status,
    settle_staged_checkpoints,
    stage_checkpoint,
    write_status,
)
from safecl.training.train import NonFiniteLossError, RunResult, TrainOptions, _NonFiniteGuard, _Run

__all__ = ["seed_batch_refusal", "train_seed_batch"]


def seed_batch_refusal(cfgs: Sequence[TrainConfig]) -> str | None:
    """Why the runs ``cfgs`` cannot train as one batch of seeds, in one line; None when they can.

    They must share their config but for the seed, have distinct seeds, name an algorithm whose
    fast variant batches seeds (``Algorithm.seed_batched``), run on the fast backend
    (``compute_backend`` "fast" or "compiled") and keep their critics in the process
    (``processes`` below 2)."""
    if not cfgs:
        return "no runs"
    first = cfgs[0]
    if any(cfg.replace(seed=first.seed) != first for cfg in cfgs[1:]):
        return "the runs differ in more than their seed"
    seeds = [cfg.seed for cfg in cfgs]
    if len(set(seeds)) != len(seeds):
        return f"two runs have the same seed ({seeds})"
    if not get_algorithm(first.algo).seed_batched:
        return f"{first.algo} does not train in seed batches (its update is not the PPO family's)"
    if first.compute_backend == "plain":
        return "seed batches run on the fast backend (compute_backend 'fast' or 'compiled'), not 'plain'"
    if (first.processes or 1) >= 2:
        return "a seed batch keeps its critics in its process: processes must be below 2"
    return None


@dataclass
class _Member:
    """One run of the batch while it trains."""

    cfg: TrainConfig
    out: Path
    run: _Run
    epochs_run: int = 0


def train_seed_batch(
    cfgs: Sequence[TrainConfig],
    outs: Sequence[str | Path],
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress_bar: bool = True,
    stop_after_epochs: int | None = None,
    should_stop: Callable[[], bool] | None = None,
    on_epoch: Callable[[dict[str, Any]], None] | None = None,
) -> list[RunResult]:
    """Train the runs ``cfgs`` into the run folders ``outs`` as one batch of seeds (see the
    module docstring); one :class:`~safecl.training.train.RunResult` per run, in their order.

    The keywords are :class:`~safecl.training.train.TrainOptions`' and mean what they mean for
    :func:`~safecl.training.train.train`, per run: ``stop_after_epochs`` counts each run's own
    epochs, ``should_stop`` is polled after every epoch of the batch, ``on_epoch`` gets every
    run's rows. Every folder's writer lock is held throughout. A run whose epoch fails on
    non-finite values is marked failed and left with its last good checkpoint (its result's
    ``failure`` says why); the others go on.
    """
    refusal = seed_batch_refusal(cfgs)
    if refusal is not None:
        raise ValueError(f"these runs cannot train as one seed batch: {refusal}")
    if len(outs) != len(cfgs):
        raise ValueError(f"{len(cfgs)} configs need {len(cfgs)} run folders, not {len(outs)}")
    options = TrainOptions(resume=resume, overwrite=overwrite, progress_bar=progress_bar,
                           stop_after_epochs=stop_after_epochs, should_stop=should_stop,
                           on_epoch=on_epoch)
    paths = [check_out_path(out) for out in outs]
    with contextlib.ExitStack() as locks:
        for path in paths:
            path.mkdir(parents=True, exist_ok=True)
            lock = FolderLock(path).acquire()
            locks.callback(lock.release)
        return _BatchTraining(list(cfgs), paths, options).run()


class _BatchTraining:
    """:func:`train_seed_batch` once every folder's lock is held."""

    def __init__(self, cfgs: list[TrainConfig], paths: list[Path], options: TrainOptions) -> None:
        self.cfgs, self.paths, self.options = cfgs, paths, options
        self.seeds = tuple(cfg.seed for cfg in cfgs)
        self.results: dict[int, RunResult] = {}
        self.members: dict[int, _Member] = {}
        self._batches: dict[tuple[int, ...], Any] = {}

    def run(self) -> list[RunResult]:
        options, bar = self.options, None
        try:
            if options.resume:
                settle_staged_checkpoints(self.paths)
            for i in range(len(self.cfgs)):
                self._open(i, options.resume, options.overwrite)
            if self.members and options.should_stop is not None and options.should_stop():
                for i, member in list(self.members.items()):
                    self._leave(i, RunResult(member.out, member.run.state.epoch, False))
            if options.progress_bar and self.members:
                from tqdm.auto import tqdm

                cfg = self.cfgs[0]
                left = sum(m.cfg.total_epochs - m.run.state.epoch for m in self.members.values())
                bar = tqdm(total=left, unit="epoch", dynamic_ncols=True,
                           desc=f"{cfg.robot}/{cfg.algo}/s{','.join(map(str, self.seeds))}")
            while self.members:
                done = self._epoch()
                if bar is not None:
                    bar.update(done)
        finally:
            if bar is not None:
                bar.close()
            for i in list(self.members):
                self.members.pop(i).run.close()
        return [self.results[i] for i in range(len(self.cfgs))]

    def _open(self, i: int, resume: bool, overwrite: bool) -> None:
        """Open run ``i``'s folder (as :func:`~safecl.training.train.train` does) and build it."""
        cfg, out = self.cfgs[i], self.paths[i]
        opened = open_run(cfg, out, resume, overwrite, run_config_document)
        if opened.finished:
            self.results[i] = RunResult(out, cfg.total_epochs, True)
            return
        self.members[i] = _Member(cfg, out, _Run(cfg, out, opened, seed_batch=self.seeds))

    def _leave(self, i: int, result: RunResult) -> None:
        self.results[i] = result
        self.members.pop(i).run.close()

    def _fail(self, i: int, error: NonFiniteLossError) -> None:
        """Run ``i`` stops on non-finite values: marked failed, its last good checkpoint kept."""
        member = self.members[i]
        write_status(member.out, "failed", run_status(member.out).get("epoch", 0), member.cfg.total_epochs)
        self._leave(i, RunResult(member.out, member.run.state.epoch, False, failure=str(error)))

    def _seed_batch(self, keys: tuple[int, ...]) -> Any:
        """The :class:`~safecl.fast.seeds.SeedBatch` of the runs ``keys``, built once per set of
        runs (and again for a run reopened after a failure)."""
        from safecl.fast.seeds import SeedBatch

        agents = [self.members[i].run.agent for i in keys]
        batch = self._batches.get(keys)
        if batch is None or any(a is not b for a, b in zip(batch.agents, agents)):
            batch = self._batches[keys] = SeedBatch(agents)
        return batch

    def _epoch(self) -> int:
        """One epoch of the runs furthest behind (all of them, unless they resumed at different
        epochs); returns how many runs trained it."""
        epoch = min(m.run.state.epoch for m in self.members.values())
        keys = tuple(i for i, m in self.members.items() if m.run.state.epoch == epoch)
        collected = self._collect(keys, epoch)
        keys = tuple(i for i in keys if i in collected)
        if not keys:
            return 0
        t0 = time.perf_counter()
        try:
            logs = self._seed_batch(keys).update([collected[i].batch for i in keys],
                                                 UpdateProgress(epoch, self.cfgs[0].total_epochs))
        except FloatingPointError as exc:
            self._update_failed(keys, epoch, exc)
            return 0
        t_update = (time.perf_counter() - t0) / len(keys)  # each run's share of the batch's update
        options = self.options
        stop_requested = options.should_stop is not None and options.should_stop()
        finished: list[tuple[int, dict[str, Any], bool]] = []  # (run, row, stopping)
        for i, update_logs in zip(keys, logs):
            member = self.members[i]
            try:
                row = member.run.finish(collected[i], update_logs, t_update)
            except NonFiniteLossError as exc:
                self._fail(i, exc)
                continue
            member.epochs_run += 1
            finished.append((i, row, stop_requested or (options.stop_after_epochs is not None
                                                        and member.epochs_run >= options.stop_after_epochs)))
        self._save(finished)
        for i, row, stopping in finished:
            if options.on_epoch is not None:
                options.on_epoch(row)
            done = row[C.EPOCH] == self.cfgs[i].total_epochs
            if done or stopping:
                self._leave(i, RunResult(self.members[i].out, row[C.EPOCH], done))
        return len(finished)

    def _collect(self, keys: tuple[int, ...], epoch: int) -> dict[int, Any]:
        """Steps 1-2 of the epoch for the runs ``keys`` in lockstep: each run's schedule, then
        the steps of all their envs together, each step's policy forward one for every run
        (:class:`~safecl.fast.networks.FusedSeeds`; its time shared out equally, as is the
        collection's wall time, ``Time/Rollout``), each run's
        collector doing the rest (:meth:`~safecl.training.rollout.Collector.observe`,
        :meth:`~safecl.training.rollout.Collector.act`). A run whose step meets non-finite
        values fails alone; the others go on."""
        from safecl.fast.networks import FusedSeeds

        t_start = time.perf_counter()
        runs = {i: self.members[i].run for i in keys}
        starts = {i: run.start_epoch(epoch) for i, run in runs.items()}
        arrays = {i: run.collector.begin() for i, run in runs.items()}
        policies = {i: run.agent.acting_policy() for i, run in runs.items()}
        live = list(keys)
        acting = FusedSeeds([policies[i] for i in live])

        def guarded(i: int, action: Callable[[], Any]) -> Any:
            run = runs[i]
            try:
                with _NonFiniteGuard(run.agent, run.ckpt_path, epoch + 1):
                    return action()
            except NonFiniteLossError as exc:
                self._fail(i, exc)
                return None

        for t in range(self.cfgs[0].steps_per_env):
            obs = {i: guarded(i, lambda i=i: runs[i].collector.observe(arrays[i])) for i in live}
            if any(o is None for o in obs.values()):
                live = [i for i in live if obs[i] is not None]
                acting = FusedSeeds([policies[i] for i in live]) if live else None
            if not live:
                return {}
            t0 = time.perf_counter()
            steps = acting.step([obs[i] for i in live], [runs[i].collector.generator for i in live],
                                [arrays[i].pending for i in live])
            share = (time.perf_counter() - t0) / len(live)
            failed = []
            for i, step in zip(live, steps):
                arrays[i].t_inference += share
                if guarded(i, lambda i=i, step=step: runs[i].collector.act(arrays[i], t, obs[i], step) or True) is None:
                    failed.append(i)
            if failed:
                live = [i for i in live if i not in failed]
                acting = FusedSeeds([policies[i] for i in live]) if live else None
        ended = {i: guarded(i, lambda i=i: runs[i].collector.end(arrays[i], policies[i], starts[i].visit_id))
                 for i in live}
        ended = {i: e for i, e in ended.items() if e is not None}
        share = (time.perf_counter() - t_start) / max(len(ended), 1)  # each run's part of the wall time
        return {i: starts[i].collected(*e, t_rollout=share) for i, e in ended.items()}

    def _save(self, finished: list[tuple[int, dict[str, Any], bool]]) -> None:
        """Every run's :meth:`_Run.save <safecl.training.train._Run.save>`, its checkpoint
        written in two phases with the others' (:mod:`safecl.runfolder.staging`), so that a kill
        never leaves the batch's checkpoints at two epochs."""
        due = []
        for i, row, stopping in finished:
            run = self.members[i].run
            run.record_epoch(row)
            if run.checkpoint_due(row, stopping):
                stage_checkpoint(run.out, run.checkpoint_bytes())
                due.append(run)
        commit_staged_checkpoints([run.out for run in due])
        for run in due:
            run.checkpointed()
        for i, row, _ in finished:
            if row[C.EPOCH] == self.cfgs[i].keep_checkpoint:
                self.members[i].run.keep_checkpoint()

    def _update_failed(self, keys: tuple[int, ...], epoch: int, exc: FloatingPointError) -> None:
        """The batch's update met non-finite values: the seeds it names fail (as one run's
        :class:`~safecl.training.train._NonFiniteGuard` words it); the others have drawn from
        their generators and stepped their multipliers for an update that was never written
        back, so they reopen from their last checkpoints (bit for bit what they would have
        been, see the module docstring) and go on."""
        failed = set(getattr(exc, "seeds", ()) or (self.cfgs[i].seed for i in keys))
        for i in keys:
            member = self.members[i]
            if member.cfg.seed in failed:
                try:
                    with _NonFiniteGuard(member.run.agent, member.run.ckpt_path, epoch + 1):
                        raise exc
                except NonFiniteLossError as error:
                    self._fail(i, error)
            else:
                self.members.pop(i).run.close()
                self._open(i, resume=True, overwrite=False)
