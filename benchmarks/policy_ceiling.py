"""What each policy class of the suite can do on each task, judged as the search's results are: imitation of
Metaworld's scripted policy with DAgger relabelling, then Metaworld's own evaluation on held-out goals.

A diagnostic, never a training signal: the scripted policies are a measuring stick for the policy classes here and
enter no run (docs/results.md, "What the policy classes can do").

For every task and class (``CLASSES``: the network, input frame and normalisation a run would search, built by the
suite's own :func:`amfea_ros.envs.engines.new_engine`, so that the imitated network is a genotype of that space):

1. the scripted policy drives ``--demos`` training goals (drawn as a run draws randomized goals, from seeds of a
   stream of their own) for ``--steps`` steps; every visited observation is labelled with its action;
2. the class's network is fitted to the labels by Adam on the squared error in the space's own coordinates (the input
   frame and ranges of the run's normaliser), its parameters kept in the gene box's weight range after every step;
3. ``--dagger`` times: the fitted network drives the training goals, the scripted policy labels what it visited, the
   labels are added and the network fitted again (Ross et al. 2011);
4. the network is written into a genotype of the space (``UnifiedSpace.encode``), decoded as any individual is, and
   judged by Metaworld's evaluation on ``--episodes`` held-out episodes (MT10's goals, seed 1, 500 steps).

    python -m benchmarks.policy_ceiling --json docs/results/policy_ceiling_laptop.json
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from amfea_ros.core import MT10, resolve_tasks
from amfea_ros.envs.engines import new_engine
from amfea_ros.envs.held_out import env_seed, evaluate_policy, scripted_policy
from amfea_ros.envs.metaworld_env import make_env, seed_goal
from amfea_ros.policy.mlp import MLPPolicy
from amfea_ros.settings import Settings

from .common import machine, write_json

CLASSES = {
    "linear": {"hidden_layers": "none", "input_frame": "relative", "obs_norm": "rollout", "activation": "relu_linear"},
    "tanh_32": {"hidden_layers": "32", "input_frame": "relative", "obs_norm": "rollout", "activation": "tanh"},
    "tanh_64x64": {"hidden_layers": "64,64", "input_frame": "relative", "obs_norm": "rollout", "activation": "tanh"},
}
"""The policy classes judged: ``--preset efficient``'s linear policy, and tanh networks on the same inputs."""

DEMO_SEED = 424_242
"""The stream of the imitation's training goals (no run, validation or held-out evaluation draws from it)."""


class SpaceClass:
    """One task's network of one class, as a run's space holds it: the input transform, the weight box, decoding."""

    def __init__(self, task: str, values: dict, steps: int) -> None:
        settings = Settings.from_flat({"tasks": task, "steps": steps, **values})
        self.space = new_engine(settings).space
        self.activation = settings.space.activation
        self.architecture = self.space.architectures[0]
        frame = self.space.input_frames[0] if self.space.input_frames is not None else None
        normaliser = self.space.input_normalisers[0] if self.space.input_normalisers is not None else None
        n = self.architecture[0]
        self.frame = np.eye(n) if frame is None else np.asarray(frame)
        self.shift, self.scale = (np.zeros(n), np.ones(n)) if normaliser is None else map(np.asarray, normaliser)
        self.bound = float(self.space.weight_bounds[1])

    def inputs(self, obs: np.ndarray) -> np.ndarray:
        """The network's own coordinates of raw observations (rows)."""
        return (obs @ self.frame.T - self.shift) / self.scale

    def policy(self, layers: list[tuple[np.ndarray, np.ndarray]]) -> tuple[MLPPolicy, np.ndarray]:
        """The suite's policy of ``layers`` (in the network's coordinates), through a genotype of the space."""
        (w, b), rest = layers[0], layers[1:]
        w_raw = (w / self.scale) @ self.frame
        b_raw = b - (w / self.scale) @ self.shift
        genotype = self.space.encode([(w_raw, b_raw), *rest], 0)
        lo, hi = self.space.gene_bounds
        assert np.all((genotype >= lo - 1e-9) & (genotype <= hi + 1e-9)), "a weight outside the gene box"
        return MLPPolicy(self.architecture, self.space.decode_flat(genotype, 0), self.activation), genotype


def _network(cls: SpaceClass):
    import torch

    sizes = cls.architecture
    layers = [torch.nn.Linear(a, b, dtype=torch.float64) for a, b in zip(sizes[:-1], sizes[1:])]
    for layer in layers:
        torch.nn.init.uniform_(layer.weight, -0.1, 0.1)
        torch.nn.init.zeros_(layer.bias)
    return layers


def _forward(layers, x, activation: str):
    import torch

    for i, layer in enumerate(layers):
        x = layer(x)
        last = i == len(layers) - 1
        if activation == "tanh" or (last and activation == "relu"):
            x = torch.tanh(x)
        elif not last:
            x = torch.relu(x)
    return x  # relu_linear: the linear output, clipped only when acting


def fit(cls: SpaceClass, layers, z: np.ndarray, y: np.ndarray, iters: int) -> None:
    import torch

    params = [p for layer in layers for p in layer.parameters()]
    opt = torch.optim.Adam(params, lr=3e-3)
    zt, yt = torch.from_numpy(z), torch.from_numpy(y)
    for _ in range(iters):
        opt.zero_grad()
        loss = torch.mean((_forward(layers, zt, cls.activation) - yt) ** 2)
        loss.backward()
        opt.step()
        with torch.no_grad():
            for p in params:
                p.clamp_(-cls.bound, cls.bound)


def rollouts(task: str, act, goals: list[int], steps: int, expert) -> tuple[np.ndarray, np.ndarray, float]:
    """The observations ``act`` visits on each training goal, the expert's action at each, and ``act``'s success."""
    env = make_env(task, max_steps=steps)
    obs_rows, labels, successes = [], [], []
    for seed in goals:
        seed_goal(env, seed, freeze=True)
        obs, _ = env.reset()
        ok = False
        for _ in range(steps):
            obs_rows.append(obs)
            labels.append(np.clip(expert(obs), -1.0, 1.0))
            obs, _, _, truncated, info = env.step(act(obs))
            ok = ok or bool(info["success"])
            if truncated:
                break
        successes.append(ok)
    return np.asarray(obs_rows), np.asarray(labels), float(np.mean(successes))


def ceiling(task: str, name: str, a: argparse.Namespace, index: int, tasks: list[str]) -> dict:
    import torch

    torch.manual_seed(a.seed)
    start = time.perf_counter()
    cls = SpaceClass(task, CLASSES[name], a.steps)
    expert = scripted_policy(task)
    goals = [int(s) for s in np.random.SeedSequence([DEMO_SEED, a.seed, index]).generate_state(a.demos)]
    obs, labels, expert_success = rollouts(task, expert, goals, a.steps, expert)
    layers = _network(cls)
    fit(cls, layers, cls.inputs(obs), labels, a.fit_iters)
    dagger = []
    for _ in range(a.dagger):
        policy, _ = cls.policy([(lay.weight.detach().numpy().copy(), lay.bias.detach().numpy().copy())
                                for lay in layers])
        more_obs, more_labels, success = rollouts(task, policy, goals, a.steps, expert)
        dagger.append(success)
        obs, labels = np.concatenate([obs, more_obs]), np.concatenate([labels, more_labels])
        fit(cls, layers, cls.inputs(obs), labels, a.fit_iters)
    policy, _ = cls.policy([(lay.weight.detach().numpy().copy(), lay.bias.detach().numpy().copy()) for lay in layers])
    held = evaluate_policy(policy, "MT10" if tasks == list(MT10) else "custom", task,
                           env_seed(tasks, index, a.held_out_seed), a.episodes)
    return {"task": task, "class": name, "held_out_success": held.success, "held_out_episodes": held.episodes,
            "training_success_per_dagger_round": dagger, "expert_training_success": expert_success,
            "labelled_states": int(len(obs)), "seconds": time.perf_counter() - start}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="MT10")
    p.add_argument("--classes", nargs="*", default=list(CLASSES), choices=list(CLASSES))
    p.add_argument("--demos", type=int, default=10, help="training goals")
    p.add_argument("--steps", type=int, default=200, help="steps per training episode")
    p.add_argument("--dagger", type=int, default=4, help="DAgger rounds after the first fit")
    p.add_argument("--fit-iters", type=int, default=1500, help="Adam steps per fit (full batch)")
    p.add_argument("--episodes", type=int, default=20, help="held-out episodes per task and class")
    p.add_argument("--held-out-seed", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default="")
    a = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    tasks = resolve_tasks(a.tasks)
    rows = []
    for index, task in enumerate(tasks):
        for name in a.classes:
            row = ceiling(task, name, a, index, tasks)
            rows.append(row)
            print(f"{task:>26} {name:>11}  held-out {row['held_out_success']:.2f}  DAgger rounds "
                  f"{[round(s, 2) for s in row['training_success_per_dagger_round']]}  ({row['seconds']:.0f} s)",
                  flush=True)
    write_json(a.json, {"settings": {k: v for k, v in vars(a).items() if k != "json"}, "classes": CLASSES,
                        "rows": rows, "command_machine": machine()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
