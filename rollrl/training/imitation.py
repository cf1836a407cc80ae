"""Imitation of the in-env planner before PPO (behaviour cloning, then fine-tuning).

Notation: o the observation the agent sees (the training env's, without the planner's action),
a* the planner's action (``info["planner_action"]``, docs/design.md §3.8), μ_θ(o) the mean of the
policy's Gaussian, V_φ(o) the value, G the discounted return of the demonstration from o.

1. Demonstrations: ``demo_steps`` env steps of the env *with* ``planner=...`` (the same env
   arguments otherwise, but for ``imitation.env``; a seed stream training never uses),
   executing a*.  With ``planner: {truth: true}`` the teacher plans from the true state with
   the true body (privileged) while o stays what the agent observes: the student learns to act
   from sensing what the true-shape planner does.  Its observation is
   the training observation followed by a* (the env appends ``planner_action`` last), so o is
   the observation without its last two entries.
2. The running observation normalization of the training env is updated with the demo
   observations (PPO continues it), and the policy is fitted by minibatch Adam on
   ``mean |μ_θ(o) − a*|² + vf_coef · mean (V_φ(o) − G)²``: the actor's mean is cloned (its
   exploration noise, log σ, is left as initialised so PPO still explores), and the critic is
   fitted to the demonstrations' Monte-Carlo returns (episodes cut by the time limit use the
   return observed so far) so that fine-tuning does not start from a random critic, which is
   known to unlearn a cloned actor in the first updates.

Written here rather than taken from a library: SB3 has no behaviour cloning, and the
``imitation`` package's BC trains a separate policy object and does not fit the critic.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from rollrl.training.config import ExperimentConfig, demo_env_kwargs

__all__ = ["DEMO_SEED_OFFSET", "collect_demonstrations", "discounted_returns", "pretrain"]

DEMO_SEED_OFFSET = 2_000_003  # demonstrations: a seed stream neither training nor eval draws


def discounted_returns(rewards: np.ndarray, dones: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = r_t + γ G_{t+1}, restarting after each episode end; rewards, dones [T, B].

    The last steps of unfinished episodes get the return observed so far (no bootstrap).

    Example:
        >>> discounted_returns(np.ones((3, 1)), np.array([[False], [True], [False]]), 0.5)[:, 0]
        array([1.5, 1. , 1. ])
    """
    returns = np.zeros(rewards.shape)
    g = np.zeros(rewards.shape[1:])
    for t in range(len(rewards) - 1, -1, -1):  # T steps of a [B] recursion: no batch loop
        g = rewards[t] + gamma * g * ~dones[t]
        returns[t] = g
    return returns


def collect_demonstrations(cfg: ExperimentConfig, seed: int) -> dict[str, np.ndarray]:
    """Run the in-env planner of ``cfg.imitation`` for ``demo_steps`` steps.

    Returns:
        ``obs`` [N, obs_dim] (training observations), ``actions`` [N, 2] (a*), ``returns``
        [N] (discounted with ppo.gamma), and ``episodes``/``successes`` (counts of finished
        demonstration episodes).
    """
    from rollrl.envs import make_vec_env

    im = cfg.imitation
    n_envs = min(im.n_envs, im.demo_steps)
    venv = make_vec_env(cfg.env.id, n_envs, seed=seed + DEMO_SEED_OFFSET,
                        **demo_env_kwargs(cfg))
    T = -(-im.demo_steps // n_envs)
    obs_buf = np.zeros((T, n_envs, venv.observation_space.shape[0] - 2), np.float32)
    act_buf = np.zeros((T, n_envs, 2), np.float32)
    rew_buf = np.zeros((T, n_envs))
    done_buf = np.zeros((T, n_envs), dtype=bool)
    obs = venv.reset()
    episodes = successes = 0
    for t in range(T):
        expert = obs[:, -2:].copy()
        obs_buf[t], act_buf[t] = obs[:, :-2], expert
        obs, rewards, dones, infos = venv.step(expert)
        rew_buf[t], done_buf[t] = rewards, dones
        for i in np.flatnonzero(dones):
            episodes += 1
            successes += bool(infos[i].get("is_success", False))
    venv.close()
    returns = discounted_returns(rew_buf, done_buf, cfg.ppo.gamma)
    n = im.demo_steps
    return {
        "obs": obs_buf.reshape(-1, obs_buf.shape[-1])[:n],
        "actions": act_buf.reshape(-1, 2)[:n],
        "returns": returns.reshape(-1)[:n],
        "episodes": episodes,
        "successes": successes,
    }


def pretrain(model: PPO, cfg: ExperimentConfig, seed: int) -> dict[str, float]:
    """Clone the planner into ``model``'s actor and fit its critic (module doc).

    Returns:
        The demonstrations' episode count and success rate, and the final actor and critic
        losses (for metadata.json).
    """
    im = cfg.imitation
    demos = collect_demonstrations(cfg, seed)
    venv = model.get_env()
    obs = demos["obs"]
    if isinstance(venv, VecNormalize):
        venv.obs_rms.update(obs)
        obs = venv.normalize_obs(obs)
    policy = model.policy
    device = policy.device
    o = torch.as_tensor(obs, dtype=torch.float32, device=device)
    a = torch.as_tensor(demos["actions"], dtype=torch.float32, device=device)
    g = torch.as_tensor(demos["returns"], dtype=torch.float32, device=device)
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    opt = torch.optim.Adam(params, lr=im.learning_rate)
    gen = torch.Generator().manual_seed(int(seed))
    n = len(o)
    actor_loss = critic_loss = float("nan")
    policy.set_training_mode(True)
    for _ in range(im.epochs):
        perm = torch.randperm(n, generator=gen)
        for start in range(0, n, im.batch_size):
            idx = perm[start : start + im.batch_size]
            features = policy.extract_features(o[idx])
            latent_pi, latent_vf = policy.mlp_extractor(features)
            mean = policy.action_net(latent_pi)
            value = policy.value_net(latent_vf).squeeze(-1)
            la = torch.mean(torch.sum((mean - a[idx]) ** 2, dim=-1))
            lv = torch.mean((value - g[idx]) ** 2)
            loss = la + cfg.ppo.vf_coef * lv
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(params, cfg.ppo.max_grad_norm)
            opt.step()
            actor_loss, critic_loss = float(la.detach()), float(lv.detach())
    policy.set_training_mode(False)
    return {
        "demo_steps": int(n),
        "demo_episodes": int(demos["episodes"]),
        "demo_success_rate": demos["successes"] / max(demos["episodes"], 1),
        "actor_loss": actor_loss,
        "critic_loss": critic_loss,
    }
