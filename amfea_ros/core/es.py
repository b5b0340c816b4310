"""An evolution-strategy search inside the multifactorial frame (``search`` ``ars``; beyond the paper,
docs/algorithm.md).

Each task k keeps a search distribution of its own, a mean ``m_k`` in gene space and the isotropic step ``es_noise``.
A generation asks, per task (:meth:`ESEngine._es_batch`):

- the centre ``m_k`` itself (the reference its transfers are judged against);
- ``n_k`` antithetic pairs ``m_k +- sigma * eps_i`` (``eps_i`` standard normal, from a seed drawn from the engine's
  generator, so that the noise is rebuilt rather than stored), all on the generation's goals (common random numbers);
- ``es_migrants`` transfer candidates, the paper's layer-wise exchange between tasks: a helping task j != k drawn
  at random, the mask of eq. (4) drawn from ``rmp[k, j, :]``; the masked shared layers come from task j's elite
  (the best member of its archive), the rest from ``m_k``. A candidate whose mask is empty is a plain sample of
  ``m_k`` (lines 19-20: mutation where nothing crossed);
- with re-evaluation, every member of the archive P again (the members deployed, validated and served);
- where something outside the search offered the task a genotype (:meth:`ESEngine.offer`: a learner's actor,
  :mod:`amfea_ros.learn`), that genotype.

When the generation is complete (:meth:`ESEngine._complete_generation`):

- each mean moves by ARS's V1-t update (Mania et al. 2018; inputs are normalised by fixed ranges where ``obs_norm``
  is ``rollout``, not by ARS V2's running statistics): the ``es_top`` best directions by ``max(r+, r-)``, the step
  ``es_step / (b * sigma_R) * sum (r+ - r-) eps`` with ``sigma_R`` the standard deviation of their 2b returns; or by
  OpenAI-ES with centred ranks (Salimans et al. 2017) with ``es_shaping`` ``centred_rank``;
- a transfer candidate that beat its task's centre on the same goals counts as C+ for its (helped, helping, layer)
  entries, one that did worse as C-; the variant's eq. (5) updates the RMP from them, as in the GA; the best
  candidate that beat the centre replaces the centre's masked layers (the exchange between distributions);
- an offered genotype that beat its task's centre on the same goals becomes the centre;
- the archive keeps the best P_k of every task from P u Q (lines 28-29), what :meth:`best` deploys;
- with ``es_solved_success`` > 0, a task whose deployed policy succeeded on that share of the fresh goals of the last
  ``es_solved_window`` generations keeps ``es_solved_directions`` pairs; the pairs it frees go to the tasks still
  unsolved (dynamic resource allocation: Gong et al., IEEE TEVC 2019). When every task counts as solved, every task
  keeps its equal share.

Everything random comes from the engine's one generator and the seeds drawn from it; the distribution state is part
of the checkpoint (``search_*`` arrays), so a resumed run continues bit for bit.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from .algorithm import AMFEA
from .generation import Transfers, apply_reevaluation, select_survivors
from .population import Clearing
from .state import EngineState, Offspring, Population

CENTRE, PLUS, MINUS, MIGRANT, REEVALUATION, OFFERED = range(6)
"""The role of each row of an ES batch (``search['role']``)."""


class ESEngine(AMFEA):
    """:class:`AMFEA`'s protocol (ask/tell, decode, best, deploy, save/load) with an evolution strategy per task in
    place of SBX and mutation. See the module docstring."""

    # -- construction ---------------------------------------------------------------------------------------------
    def _initial_state(self, rng: np.random.Generator) -> EngineState:
        state = EngineState(rng, self._initial_rmp())
        lo, hi = self.space.gene_bounds
        mean = np.full((self.num_tasks, self.space.dim), 0.5 * (lo + hi))
        if self.config.init_weight_scale > 0:
            half = self.config.init_weight_scale * self._gene_per_param
            mean += rng.uniform(-half, half, size=mean.shape)
        state.search = {"mean": np.clip(mean, lo, hi),
                        "judged": np.zeros((self.num_tasks, self.config.es_solved_window)),
                        "judged_count": np.zeros(1, dtype=np.int64)}
        return state

    @property
    def _gene_per_param(self) -> float:
        (gl, gh), (wl, wh) = self.space.gene_bounds, self.space.weight_bounds
        return (gh - gl) / (wh - wl)

    # -- the search state, read-only ------------------------------------------------------------------------------
    @property
    def means(self) -> np.ndarray:
        """(K, D) the mean of every task's search distribution, in gene space."""
        return self.state.search["mean"]

    def offer(self, task: int, genes: np.ndarray) -> None:
        """A genotype for ``task`` to evaluate with the next generation's batch (clipped to the gene box; a later
        offer before that batch replaces it). ValueError once the next batch is built, or for a genotype of
        another size or not finite."""
        genes = np.asarray(genes, dtype=np.float64)
        if genes.shape != (self.space.dim,) or not np.all(np.isfinite(genes)):
            raise ValueError(f"an offer is {self.space.dim} finite genes, got shape {genes.shape}")
        if not 0 <= task < self.num_tasks:
            raise ValueError(f"no task {task}")
        if self.state.batch is not None or self.done:
            raise ValueError("an offer goes into the next batch: make it between a generation's end and the ask "
                             "that follows")
        search = self.state.search
        if "offer" not in search:
            search["offer"] = np.zeros((self.num_tasks, self.space.dim))
            search["offered"] = np.zeros(self.num_tasks, dtype=bool)
        search["offer"][task] = np.clip(genes, *self.space.gene_bounds)
        search["offered"][task] = True

    @property
    def solved(self) -> np.ndarray:
        """(K,) bool: the tasks that keep only ``es_solved_directions`` pairs (never, with ``es_solved_success`` 0)."""
        cfg, search = self.config, self.state.search
        if cfg.es_solved_success <= 0 or int(search["judged_count"][0]) < cfg.es_solved_window:
            return np.zeros(self.num_tasks, dtype=bool)
        return search["judged"].mean(axis=1) >= cfg.es_solved_success

    def directions(self) -> np.ndarray:
        """(K,) antithetic pairs per task in the next batch: equal shares, or fewer for solved tasks and their
        pairs spread over the unsolved ones (the lowest task indices take the remainder)."""
        cfg, k = self.config, self.num_tasks
        share = np.full(k, cfg.es_directions, dtype=np.int64)
        solved = self.solved
        if solved.any() and not solved.all():
            few = min(cfg.es_solved_directions, cfg.es_directions)
            share[solved] = few
            unsolved = np.flatnonzero(~solved)
            spare = int(solved.sum()) * (cfg.es_directions - few)
            share[unsolved] += spare // unsolved.size
            share[unsolved[: spare % unsolved.size]] += 1
        return share

    def ask_known(self) -> list:
        """Nothing: how many rows come before the archive's re-evaluations (centres, pairs, migrants, each task's
        share of the directions) is known only once the batch is built."""
        return []

    # -- Algorithm 1 with an ES in place of lines 10-20 -------------------------------------------------------------
    def _ensure_batch(self) -> Offspring:
        s = self.state
        if s.batch is None:
            s.batch = self._es_batch(s.rng)
            s.next_id += s.batch.ids.size
        return s.batch

    def _noise(self, seed: int, rows: int) -> np.ndarray:
        return np.random.Generator(np.random.PCG64(seed)).standard_normal((rows, self.space.dim))

    def _es_batch(self, rng: np.random.Generator) -> Offspring:
        cfg, space, s = self.config, self.space, self.state
        lo, hi = space.gene_bounds
        sigma = cfg.es_noise * self._gene_per_param
        share = self.directions()
        seed = int(rng.integers(2**63))
        eps = self._noise(seed, int(share.sum()))
        elite = self._elites() if s.population is not None else None
        genes, skill, role, direction, helping, masks, source = [], [], [], [], [], [], []

        def add(g, task, r, d=-1, h=-1, m=None, src=-1):
            genes.append(np.clip(g, lo, hi))
            skill.append(task)
            role.append(r)
            direction.append(d)
            helping.append(h)
            masks.append(np.zeros(space.shared_layers, dtype=bool) if m is None else m)
            source.append(src)

        first = 0
        for k in range(self.num_tasks):
            mean = s.search["mean"][k]
            add(mean, k, CENTRE)
            for genes_, role_, direction_ in self._samples(k, mean, sigma * eps[first: first + int(share[k])], first):
                add(genes_, k, role_, direction_)
            first += int(share[k])
            others = np.delete(np.arange(self.num_tasks), k)
            for _ in range(cfg.es_migrants):
                crossed = np.zeros(1, dtype=bool)
                if others.size and s.population is not None:  # (no elite before the archive: plain samples)
                    j = int(others[rng.integers(others.size)])
                    mask, crossed = self.variant.draw_layer_masks(rng, s.rmp, self.valid, np.asarray([k]),
                                                                  np.asarray([j]), cfg)
                if crossed[0]:
                    child = mean.copy()
                    self._copy_layers(child, elite[j], mask[0])
                    add(child, k, MIGRANT, h=j, m=mask[0].copy())
                else:
                    add(mean + sigma * rng.standard_normal(space.dim), k, MIGRANT)
            if "offered" in s.search and s.search["offered"][k]:
                add(s.search["offer"][k], k, OFFERED)
                s.search["offered"][k] = False
        if self.reevaluate and s.population is not None:
            for row in range(s.population.ids.size):
                add(s.population.genes[row], int(s.population.skill[row]), REEVALUATION, src=row)
        s.search.update(role=np.asarray(role, dtype=np.int8), direction=np.asarray(direction, dtype=np.int64),
                        noise_seed=np.asarray([seed], dtype=np.uint64))
        n = len(skill)
        return Offspring.new(np.asarray(genes, dtype=np.float32), np.asarray(skill), s.next_id,
                             ref_row=np.full(n, -1, dtype=np.int64), helping=np.asarray(helping, dtype=np.int64),
                             mask=np.asarray(masks, dtype=bool).reshape(n, space.shared_layers),
                             source_row=np.asarray(source, dtype=np.int64))

    def _samples(self, task: int, mean: np.ndarray, steps: np.ndarray, first: int):
        """Task ``task``'s samples of this batch as (genes, role, direction): ``mean +- step`` for each of its
        antithetic ``steps`` (sigma times its noise rows, the first of them row ``first`` of the batch's noise)."""
        del task
        for i, step in enumerate(steps, start=first):
            yield mean + step, PLUS, i
            yield mean - step, MINUS, i

    def _copy_layers(self, into: np.ndarray, source: np.ndarray, mask: np.ndarray) -> None:
        """The shared layers ``mask`` selects, from ``source`` into ``into`` (in place)."""
        for layer in np.flatnonzero(mask):
            start, stop = self.space.shared_layer_range(int(layer))
            into[start:stop] = source[start:stop]

    def _elites(self) -> np.ndarray:
        """(K, D) each task's best archive member."""
        pop = self.population
        return np.stack([pop.genes[self.ranked(k)[0]] for k in range(self.num_tasks)]).astype(np.float64)

    def _complete_generation(self) -> dict:
        s, batch, cfg = self.state, self.state.batch, self.config
        role, direction = s.search["role"], s.search["direction"]
        first = s.population is None
        solved = self.solved  # what decided this batch's shares
        judged = self._judged_success(batch, role)
        if not first:
            apply_reevaluation(s.population, batch)
        children = batch.children()
        transfers = self._transfers(batch, role)
        self._move_means(batch, role, direction)
        sizes = [cfg.pop_per_task] * self.num_tasks
        if first:
            clearing = (Clearing((children.genes,), self.space.task_genes, cfg.clearing_radius)
                        if cfg.clearing_radius > 0 else None)
            keep = self.variant.select(children.skill, children.fitness, children.ids, children.success, sizes,
                                       clearing)
            s.population = Population(**{f.name: getattr(children, f.name)[keep].copy() for f in fields(Population)})
        else:
            select_survivors(s.population, children, self.variant, sizes, cfg.clearing_radius, self.space.task_genes)
            s.generation += 1
            s.deployed = {}
        s.rmp = self.variant.update_rmp(s.rmp, transfers, self.valid, cfg)
        self._remember(judged)
        s.env_steps_total += int(batch.steps.sum())
        s.evaluations_total += int(batch.ids.size)
        s.batch = None
        record = self._record(batch, children, *transfers.counts(self.num_tasks, self.space.shared_layers))
        record["es_directions"] = [int((role[batch.skill == k] == PLUS).sum()) for k in range(self.num_tasks)]
        if np.any(role == OFFERED):
            (record["offered_fitness"], record["offered_became_centre"],
             record["offered_centre_fitness"]) = self._offer_outcome(batch, role)
        record["es_solved"] = solved.tolist()
        return record

    def _offer_outcome(self, batch: Offspring, role: np.ndarray) -> tuple[list, list, list]:
        """Per task, the offered genotype's fitness (None: none offered), whether it beat the centre, and the
        centre's fitness."""
        fitness, won, centres = [], [], []
        for k in range(self.num_tasks):
            rows = np.flatnonzero((batch.skill == k) & (role == OFFERED))
            centre = batch.fitness[(batch.skill == k) & (role == CENTRE)][0]
            fitness.append(float(batch.fitness[rows[0]]) if rows.size else None)
            won.append(bool(rows.size and batch.fitness[rows[0]] > centre))
            centres.append(float(centre))
        return fitness, won, centres

    def _judged_success(self, batch: Offspring, role: np.ndarray) -> np.ndarray:
        """Per task, the success on this generation's goals of what it deploys: its best archive member evaluated
        again (fresh goals), else (no archive yet, or no re-evaluation) its centre."""
        out = np.zeros(self.num_tasks)
        for k in range(self.num_tasks):
            row = np.flatnonzero((batch.skill == k) & (role == CENTRE))[0]
            if self.population is not None:
                again = np.flatnonzero(batch.source_row == self.ranked(k)[0])
                row = again[0] if again.size else row
            out[k] = batch.success[row]
        return out

    def _remember(self, judged: np.ndarray) -> None:
        search = self.state.search
        window = search["judged"].shape[1]
        count = int(search["judged_count"][0])
        search["judged"][:, count % window] = judged
        search["judged_count"][0] = count + 1

    def _transfers(self, batch: Offspring, role: np.ndarray) -> Transfers:
        """Line 25 for the transfer candidates: each against its task's centre, on the same goals."""
        rows = np.flatnonzero((role == MIGRANT) & (batch.helping >= 0))
        centre = {int(batch.skill[r]): float(batch.fitness[r]) for r in np.flatnonzero(role == CENTRE)}
        diff = batch.fitness[rows] - np.asarray([centre[int(k)] for k in batch.skill[rows]])
        return Transfers(batch.skill[rows], batch.helping[rows], batch.mask[rows], diff)

    def _update_distributions(self, batch: Offspring, role: np.ndarray, direction: np.ndarray) -> None:
        """Every task's mean moved by its samples' returns (ARS V1-t, or centred ranks)."""
        cfg, search = self.config, self.state.search
        step = cfg.es_step * self._gene_per_param
        eps = self._noise(int(search["noise_seed"][0]), int(direction.max()) + 1 if direction.size else 0)
        for k in range(self.num_tasks):
            plus = np.flatnonzero((batch.skill == k) & (role == PLUS))
            minus = np.flatnonzero((batch.skill == k) & (role == MINUS))
            if plus.size:  # pairs in direction order: plus[i] and minus[i] share direction[plus[i]]
                search["mean"][k] += step * self._direction(batch.fitness[plus], batch.fitness[minus],
                                                            eps[direction[plus]])

    def _move_means(self, batch: Offspring, role: np.ndarray, direction: np.ndarray) -> None:
        search = self.state.search
        lo, hi = self.space.gene_bounds
        self._update_distributions(batch, role, direction)
        for k in range(self.num_tasks):
            rows = np.flatnonzero((role == MIGRANT) & (batch.skill == k) & (batch.helping >= 0))
            better = rows[batch.fitness[rows] > batch.fitness[(batch.skill == k) & (role == CENTRE)][0]]
            if better.size:  # the best candidate that beat the centre gives the centre its masked layers
                winner = better[np.argmax(batch.fitness[better])]
                self._copy_layers(search["mean"][k], batch.genes[winner], batch.mask[winner])
            centre = batch.fitness[(batch.skill == k) & (role == CENTRE)][0]
            offered = np.flatnonzero((role == OFFERED) & (batch.skill == k))
            if offered.size and batch.fitness[offered[0]] > centre:  # an offer that beat the centre replaces it
                search["mean"][k] = batch.genes[offered[0]]
            np.clip(search["mean"][k], lo, hi, out=search["mean"][k])

    def _direction(self, r_plus: np.ndarray, r_minus: np.ndarray, eps: np.ndarray) -> np.ndarray:
        """The update direction of one task from its antithetic returns (before the step size)."""
        cfg = self.config
        if cfg.es_shaping == "centred_rank":
            returns = np.concatenate([r_plus, r_minus])
            ranks = np.empty(returns.size)
            ranks[np.argsort(returns, kind="stable")] = np.arange(returns.size)
            _, tie, counts = np.unique(returns, return_inverse=True, return_counts=True)
            ranks = (np.bincount(tie, ranks) / counts)[tie]  # equal returns share their average rank
            centred = ranks / max(1, returns.size - 1) - 0.5
            return (centred[: r_plus.size] - centred[r_plus.size :]) @ eps / r_plus.size
        b = min(cfg.es_top or r_plus.size, r_plus.size)
        top = np.argsort(-np.maximum(r_plus, r_minus), kind="stable")[:b]
        spread = float(np.std(np.concatenate([r_plus[top], r_minus[top]])))
        if spread == 0.0:
            return np.zeros(eps.shape[1])
        return (r_plus[top] - r_minus[top]) @ eps[top] / (b * spread)
