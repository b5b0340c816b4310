"""TD3 (Fujimoto et al. 2018) for K tasks at once: per task an actor of the task's own network and twin critics,
all K of each held as one stack of weights and trained by batched matrix products (one gradient step moves every
task's agent; the tasks share nothing but the arithmetic).

The actor is the policy the genes encode, in the frame the genes encode it in: the task's input frame and
normalisation (:class:`amfea_ros.core.UnifiedSpace`) are applied to the observations, and its weights are the
unfolded parameters of its genes, kept inside the space's weight bounds. So :meth:`TaskTD3.actor_params` gives
genes exactly (``space.params_to_genes``), and the network those genes decode to acts as the actor does.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from ..core import UnifiedSpace

HIDDEN = {"tanh": "tanh", "relu": "relu", "relu_linear": "relu"}
OUTPUT = {"tanh": "tanh", "relu": "tanh", "relu_linear": "clip"}
"""The hidden and output activations of each policy activation (:class:`amfea_ros.policy.mlp.MLPPolicy`)."""


class TaskMLPs(torch.nn.Module):
    """``count`` networks of one architecture ``widths``: input ``(count, batch, widths[0])``."""

    def __init__(self, count: int, widths: tuple[int, ...], hidden: str, output: str,
                 generator: torch.Generator) -> None:
        super().__init__()
        self.hidden, self.output = hidden, output
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for n_in, n_out in zip(widths[:-1], widths[1:]):
            bound = 1.0 / np.sqrt(n_in)  # torch.nn.Linear's initialisation
            self.weights.append(torch.nn.Parameter(
                (torch.rand(count, n_out, n_in, generator=generator) * 2 - 1) * bound))
            self.biases.append(torch.nn.Parameter((torch.rand(count, n_out, generator=generator) * 2 - 1) * bound))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))
            kind = self.output if i == last else self.hidden
            if kind == "tanh":
                x = torch.tanh(x)
            elif kind == "relu":
                x = torch.relu(x)
            elif kind == "clip":
                x = torch.clamp(x, -1.0, 1.0)
        return x


class TaskTD3:
    """TD3 agents of every task of ``space`` (one architecture for all), actors started from ``genes`` (K, D)."""

    def __init__(self, space: UnifiedSpace, activation: str, genes: np.ndarray, settings, seed: int) -> None:
        archs = set(space.architectures)
        if len(archs) != 1:
            raise ValueError(f"the learner needs one network architecture for every task, got {sorted(archs)}: "
                             "set hidden_layers")
        self.space, self.settings = space, settings
        self.arch = space.architectures[0]
        k, n_in, n_act = space.num_tasks, self.arch[0], self.arch[-1]
        self.generator = torch.Generator().manual_seed(int(seed))
        self.actor = TaskMLPs(k, self.arch, HIDDEN[activation], OUTPUT[activation], self.generator)
        self.set_actors(genes)
        widths = (n_in + n_act, settings.learner_hidden, settings.learner_hidden, 1)
        self.critic = TaskMLPs(2 * k, widths, "relu", "none", self.generator)
        self.actor_target, self.critic_target = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=settings.learner_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=settings.learner_lr)
        self.updates = 0
        # x -> (T x - shift) / scale per task, as A x - c
        a, c = np.zeros((k, n_in, n_in)), np.zeros((k, n_in))
        for task in range(k):
            frame = space.input_frames[task] if space.input_frames is not None else None
            norm = space.input_normalisers[task] if space.input_normalisers is not None else None
            t = np.eye(n_in) if frame is None else frame
            shift, scale = (np.zeros(n_in), np.ones(n_in)) if norm is None else norm
            a[task], c[task] = t / scale[:, None], shift / scale
        self._a = torch.tensor(a, dtype=torch.float32)
        self._c = torch.tensor(c, dtype=torch.float32).unsqueeze(1)

    # -- actors <-> genes -----------------------------------------------------------------------------------------
    def set_actors(self, genes: np.ndarray, tasks=None) -> None:
        """The actor (and its target) of every task, or of ``tasks``, from its genes (row k of ``genes``)."""
        with torch.no_grad():
            for task in range(self.space.num_tasks) if tasks is None else tasks:
                params = self.space.genes_to_params(np.asarray(genes[task], dtype=np.float64)[
                    self.space.task_genes[task]])
                for i, (w, b) in enumerate(self.space.split_flat(params, task)):
                    self.actor.weights[i][task] = torch.tensor(w, dtype=torch.float32)
                    self.actor.biases[i][task] = torch.tensor(b, dtype=torch.float32)
                    if hasattr(self, "actor_target"):
                        self.actor_target.weights[i][task] = self.actor.weights[i][task]
                        self.actor_target.biases[i][task] = self.actor.biases[i][task]

    def actor_params(self, task: int) -> np.ndarray:
        """The flat unfolded parameters of ``task``'s actor (W1, b1, ...; what its genes map to)."""
        parts = []
        for w, b in zip(self.actor.weights, self.actor.biases):
            parts += [w[task].detach().double().numpy().ravel(), b[task].detach().double().numpy()]
        return np.concatenate(parts)

    def actor_genes(self, task: int, into: np.ndarray) -> np.ndarray:
        """A copy of genotype ``into`` with ``task``'s genes those of its actor."""
        out = np.array(into, dtype=np.float64)
        out[self.space.task_genes[task]] = self.space.params_to_genes(self.actor_params(task))
        return out

    # -- training -------------------------------------------------------------------------------------------------
    def inputs(self, obs: torch.Tensor) -> torch.Tensor:
        """Observations (K, B, n) in each task's frame, normalised."""
        return torch.bmm(obs, self._a.transpose(1, 2)) - self._c

    def _q(self, net: TaskMLPs, x: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        both = net(torch.cat([x, action], dim=2).repeat(2, 1, 1))
        k = x.shape[0]
        return both[:k], both[k:]

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """One gradient step of every task's critics (and, every ``learner_policy_delay``, of its actor)."""
        s = self.settings
        obs, nxt = (self.inputs(torch.from_numpy(batch[key])) for key in ("obs", "next_obs"))
        action = torch.from_numpy(batch["action"])
        paid = batch["reward" if s.learner_reward == "env" else "fitness"]
        reward = torch.from_numpy(paid).unsqueeze(2) * s.learner_reward_scale
        with torch.no_grad():
            noise = torch.randn(action.shape, generator=self.generator) * s.learner_policy_noise
            noise = noise.clamp(-s.learner_noise_clip, s.learner_noise_clip)
            next_action = (self.actor_target(nxt) + noise).clamp(-1.0, 1.0)
            target = reward + s.learner_gamma * torch.minimum(*self._q(self.critic_target, nxt, next_action))
        q1, q2 = self._q(self.critic, obs, action)
        critic_loss = (((q1 - target) ** 2).mean(dim=(1, 2)) + ((q2 - target) ** 2).mean(dim=(1, 2))).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.updates += 1
        out = {"critic_loss": float(critic_loss.detach()) / obs.shape[0]}
        if self.updates % s.learner_policy_delay == 0:
            actor_loss = -self._q(self.critic, obs, self.actor(obs))[0].mean(dim=(1, 2)).sum()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            lo, hi = self.space.weight_bounds
            with torch.no_grad():
                for p in self.actor.parameters():
                    p.clamp_(lo, hi)  # the genes' box
            self._polyak()
            out["actor_loss"] = float(actor_loss.detach()) / obs.shape[0]
        return out

    def _polyak(self) -> None:
        tau = self.settings.learner_tau
        with torch.no_grad():
            for net, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                for p, t in zip(net.parameters(), target.parameters()):
                    t.mul_(1.0 - tau).add_(p, alpha=tau)

    # -- checkpoint -----------------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "generator": self.generator.get_state(), "updates": self.updates}

    def load_state_dict(self, state: dict) -> None:
        for name in ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt"):
            getattr(self, name).load_state_dict(state[name])
        self.generator.set_state(state["generator"])
        self.updates = int(state["updates"])
