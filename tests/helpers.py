"""Shared test helpers (imported by the tests as a plain module)."""

import numpy as np


def quadratic_fitness(targets):
    """Synthetic multitask problem over decoded parameters: task k maximises -||params - targets[k]||^2."""

    def fitness(engine, request):
        params = engine.decode(request.individual_id, np.float64)
        return -float(np.sum((params - targets[request.task]) ** 2))

    return fitness


def drive(engine, fitness, *, shuffle_seed=None, chunk=None, stop_after=None):
    """Pump ask/tell to the end (or ``stop_after`` generations); results told in shuffled chunks if asked."""
    rng = np.random.default_rng(shuffle_seed)
    records = []
    while not engine.done:
        requests = engine.ask()
        if shuffle_seed is not None:
            requests = [requests[i] for i in rng.permutation(len(requests))]
        step = chunk or len(requests)
        for i in range(0, len(requests), step):
            part = requests[i : i + step]
            records += engine.tell([r.individual_id for r in part], [fitness(engine, r) for r in part])
        if stop_after is not None and records and records[-1]["generation"] >= stop_after:
            break
    return records
