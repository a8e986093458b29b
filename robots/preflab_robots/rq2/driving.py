"""Driving: a two-car highway scene, random driving, and a VAE's 4-D latent space.

The paper's domain uses the driving simulator of Sadigh et al. (2016): a
straight road, the robot car and one other car, an 8-D state (each car's
position, heading and forward speed), continuous actions (angular velocity
and linear acceleration), 200 steps at 30 Hz, a dataset of robot driving
from randomly sampled actions and a variational autoencoder's latent space
as the representation. This module is PrefLab's own implementation of that
description (the simulator's code is not used):

* **Road.** Three lanes of 3.7 m along +x (centres y = -3.7, 0, 3.7 m; the
  tarmac ends 1.85 m beyond the outer centres). Cars are 4.5 m x 1.8 m.
* **Dynamics.** Per car, the unicycle model of Sadigh et al.: x' = v cos θ,
  y' = v sin θ, θ' = ω, v' = a, integrated with explicit Euler at
  dt = 1/30 s. The robot's actions are (ω, a); the other car drives straight
  in the middle lane at constant speed, as the simulator's scripted car does.
* **Start.** The robot in the right lane at x = 0, 25 m/s, heading along the
  road; the other car in the middle lane 12 m ahead at 24 m/s. The robot
  can stay behind, merge in front or behind, or pass on the left.
* **Random actions.** Each action is a smooth random signal: values drawn
  uniformly at six evenly spaced knots (ω within +-0.06 rad/s, a within
  +-3 m/s^2) joined by a cubic spline through the 200 steps. (Independent
  per-step noise would average out to nearly the same straight drive every
  time.) A sampled drive is kept only if the robot stays on the tarmac,
  never comes within a car's size of the other car, keeps its heading within
  +-0.5 rad and its speed within 10-40 m/s; the rejections are counted.
* **VAE** (torch). Input: the robot car's 4 state channels over 200 steps,
  each channel standardised over the dataset, flattened (800 values; the
  other car's path is the same in every item and carries nothing). Encoder
  800-256-128 (ReLU) -> mean and log-variance of a 4-D Gaussian; decoder
  4-128-256-800; loss = squared reconstruction error summed over the 800
  values + KL to N(0, I) (a unit-variance Gaussian likelihood), Adam 1e-3,
  batches of 64, 300 epochs (100 for builds under 100 items). The
  representation is the encoder's mean.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from preflab_robots.representation import standardise
from preflab_robots.rq2.base import DIM, Generated, Progress, require_modules

N_STEPS = 200
RATE_HZ = 30
DT = 1.0 / RATE_HZ
LANE_WIDTH = 3.7
LANES = (-LANE_WIDTH, 0.0, LANE_WIDTH)
ROAD_HALF_WIDTH = 1.5 * LANE_WIDTH
CAR_LENGTH, CAR_WIDTH = 4.5, 1.8
ROBOT_START = (0.0, -LANE_WIDTH, 0.0, 25.0)  # x, y, heading, speed
OTHER_START = (12.0, 0.0, 0.0, 24.0)
N_KNOTS = 6
DRAW_BATCH = 256  # drives simulated at once
OMEGA_MAX = 0.06  # rad/s
ACCEL_MAX = 3.0  # m/s^2
HEADING_MAX = 0.5  # rad
SPEED_RANGE = (10.0, 40.0)
STATE_NAMES = (
    "robot_x", "robot_y", "robot_heading", "robot_speed",
    "other_x", "other_y", "other_heading", "other_speed",
)  # fmt: skip
VAE_HIDDEN = (256, 128)
VAE_EPOCHS = 300
VAE_EPOCHS_SMALL = 100  # builds under 100 items (tests): one batch per epoch, fewer epochs
VAE_BATCH = 64
VAE_LR = 1e-3


def simulate(actions: np.ndarray) -> np.ndarray:
    """States (..., 200, 8) of both cars under the robot's actions (..., 200, 2) = (ω, a)."""
    actions = np.asarray(actions, dtype=np.float64)
    batch = actions.shape[:-2]
    states = np.empty((*batch, N_STEPS, 8))
    robot = np.broadcast_to(np.array(ROBOT_START), (*batch, 4)).copy()
    other = np.broadcast_to(np.array(OTHER_START), (*batch, 4)).copy()
    for t in range(N_STEPS):
        states[..., t, :4] = robot
        states[..., t, 4:] = other
        for car, (omega, accel) in ((robot, actions[..., t, :].T), (other, (0.0, 0.0))):
            x, y, theta, v = car[..., 0].copy(), car[..., 1].copy(), car[..., 2].copy(), car[..., 3]
            car[..., 0] = x + DT * v * np.cos(theta)  # x' = v cos θ
            car[..., 1] = y + DT * v * np.sin(theta)  # y' = v sin θ
            car[..., 2] = theta + DT * omega  # θ' = ω
            car[..., 3] = v + DT * accel  # v' = a
    return states


def random_actions(rng: np.random.Generator, m: int) -> np.ndarray:
    """``m`` smooth random (ω, a) signals (m, 200, 2): uniform knot values, cubic spline."""
    from scipy.interpolate import CubicSpline

    knots_t = np.linspace(0, N_STEPS - 1, N_KNOTS)
    values = rng.uniform(-1, 1, size=(N_KNOTS, m, 2)) * np.array([OMEGA_MAX, ACCEL_MAX])
    spline = CubicSpline(knots_t, values, axis=0, bc_type="natural")
    actions = np.moveaxis(np.asarray(spline(np.arange(N_STEPS))), 0, 1)
    clipped: np.ndarray = np.clip(actions, [-OMEGA_MAX, -ACCEL_MAX], [OMEGA_MAX, ACCEL_MAX])
    return clipped


def rejection(states: np.ndarray) -> str | None:
    """Why a drive is not kept (None if it is)."""
    robot, other = states[:, :4], states[:, 4:]
    # The car's corners stay on the tarmac (small heading: half width + half length * sin θ).
    reach = CAR_WIDTH / 2 + CAR_LENGTH / 2 * np.abs(np.sin(robot[:, 2]))
    if np.any(np.abs(robot[:, 1]) + reach > ROAD_HALF_WIDTH):
        return "off_road"
    if np.any(np.abs(robot[:, 2]) > HEADING_MAX):
        return "heading"
    if np.any((robot[:, 3] < SPEED_RANGE[0]) | (robot[:, 3] > SPEED_RANGE[1])):
        return "speed"
    gap_x = np.abs(robot[:, 0] - other[:, 0])
    gap_y = np.abs(robot[:, 1] - other[:, 1])
    if np.any((gap_x < CAR_LENGTH) & (gap_y < CAR_WIDTH)):
        return "collision"
    return None


def generate(n_items: int, *, seed: int, jobs: int = 1, progress: Progress) -> Generated:
    del jobs  # generation takes a second; the VAE trains on one thread for determinism
    require_modules("driving", "torch")
    rng = np.random.default_rng([seed, 0xD21])
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    kept_actions: list[np.ndarray] = []
    kept_states: list[np.ndarray] = []
    rejected: dict[str, int] = {"off_road": 0, "heading": 0, "speed": 0, "collision": 0}
    attempts = 0
    progress.stage("driving: random drives", n_items)
    while len(kept_states) < n_items:
        if attempts > 50 * n_items:
            raise RuntimeError(f"only {len(kept_states)} of {attempts} random drives were kept")
        batch_actions = random_actions(rng, DRAW_BATCH)
        for actions, states in zip(batch_actions, simulate(batch_actions), strict=True):
            if len(kept_states) == n_items:
                break  # the rest of the batch is never looked at, nor counted
            attempts += 1
            reason = rejection(states)
            if reason is None:
                kept_actions.append(actions)
                kept_states.append(states)
                progress.advance(1)
            else:
                rejected[reason] += 1
    trajectories = np.stack(kept_states)
    actions = np.stack(kept_actions)
    seconds["generate_s"] = time.perf_counter() - started

    started = time.perf_counter()
    epochs = VAE_EPOCHS if n_items >= 100 else VAE_EPOCHS_SMALL
    codes, vae_info = train_vae(trajectories[:, :, :4], seed=seed, progress=progress, epochs=epochs)
    seconds["vae_s"] = time.perf_counter() - started

    final_lane = np.argmin(np.abs(trajectories[:, -1, 1][:, None] - np.array(LANES)), axis=1)
    ahead = trajectories[:, -1, 0] > trajectories[:, -1, 4]
    metadata: dict[str, Any] = {
        "robot": "autonomous car on a three-lane highway with one other car (PrefLab's simulator)",
        "description": (
            "The robot car drives along a straight highway beside another car; items differ in "
            "how it steers, speeds up or slows down, and where it merges. Each trajectory: 200 "
            "states of both cars (position, heading, speed) at 30 Hz."
        ),
        "duration_s": N_STEPS / RATE_HZ,
        "frame_rate": RATE_HZ,
        "state_rate_hz": RATE_HZ,
        "n_states": N_STEPS,
        "joint_names": list(STATE_NAMES),
        "joint_units": "m, m, rad, m/s (per car)",
        "representation": vae_info,
        "generation": {
            "attempts": attempts,
            "rejected": rejected,
            "knots": N_KNOTS,
            "omega_max_rad_s": OMEGA_MAX,
            "accel_max_m_s2": ACCEL_MAX,
            "heading_max_rad": HEADING_MAX,
            "speed_range_m_s": list(SPEED_RANGE),
            "final_lane_share": {
                name: float(np.mean(final_lane == i))
                for i, name in enumerate(("right", "middle", "left"))
            },
            "ends_ahead_of_other_share": float(np.mean(ahead)),
        },
        "scene": {
            "lane_centres_m": list(LANES),
            "road_half_width_m": ROAD_HALF_WIDTH,
            "car_size_m": [CAR_LENGTH, CAR_WIDTH],
            "robot_start": list(ROBOT_START),
            "other_start": list(OTHER_START),
            "dt_s": DT,
        },
        # Clips: both cars drawn top-down (the driving plug-in).
        "has_clips": True,
        "stimulus_kind": "video",
        "clip_renderer": "driving",
        "stimulus": {
            "kind": "video",
            "renderer": "preflab_robots.rq2.clips:driving_clips",
            "source": (
                "trajectories[i]: both cars' (x, y, heading, speed) at 30 Hz on the road in "
                "metadata.scene, drawn top-down; extras.actions[i] holds the robot's (ω, a)"
            ),
        },
    }
    return Generated(
        codes=codes,
        metadata=metadata,
        trajectories=trajectories,
        extras={"actions": actions},
        seconds=seconds,
    )


def train_vae(
    robot_states: np.ndarray, *, seed: int, progress: Progress, epochs: int = VAE_EPOCHS
) -> tuple[np.ndarray, dict[str, Any]]:
    """Train the VAE on (n, 200, 4) robot states; return the latent means (n, 4) and a report."""
    import torch
    from torch import nn

    n = len(robot_states)
    x_np, mean, std = standardise(robot_states)
    n_in = x_np.shape[1]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: the same seed gives the same bytes on any machine
    try:
        torch.manual_seed(seed)
        h1, h2 = VAE_HIDDEN
        encoder = nn.Sequential(nn.Linear(n_in, h1), nn.ReLU(), nn.Linear(h1, h2), nn.ReLU())
        to_mu, to_logvar = nn.Linear(h2, DIM), nn.Linear(h2, DIM)
        decoder = nn.Sequential(
            nn.Linear(DIM, h2), nn.ReLU(), nn.Linear(h2, h1), nn.ReLU(), nn.Linear(h1, n_in)
        )
        modules = nn.ModuleList([encoder, to_mu, to_logvar, decoder]).double()
        optimiser = torch.optim.Adam(modules.parameters(), lr=VAE_LR)
        x = torch.from_numpy(x_np)
        order_rng = np.random.default_rng([seed, 0xAE])
        progress.stage("driving: VAE epochs", epochs)
        for _ in range(epochs):
            for batch in np.array_split(order_rng.permutation(n), max(1, n // VAE_BATCH)):
                xb = x[torch.from_numpy(batch)]
                hidden = encoder(xb)
                mu, logvar = to_mu(hidden), to_logvar(hidden)
                z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
                recon = ((decoder(z) - xb) ** 2).sum(dim=1)
                kl = 0.5 * (mu**2 + logvar.exp() - 1 - logvar).sum(dim=1)  # KL(q(z|x) || N(0, I))
                loss = (recon + kl).mean()
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
            progress.advance(1)
        with torch.no_grad():
            hidden = encoder(x)
            mu, logvar = to_mu(hidden), to_logvar(hidden)
            reconstruction = decoder(mu).numpy()
            kl_per_dim = (0.5 * (mu**2 + logvar.exp() - 1 - logvar)).mean(dim=0).numpy()
            codes = mu.numpy().copy()
    finally:
        torch.set_num_threads(threads)
    residual = reconstruction - x_np
    info: dict[str, Any] = {
        "kind": "vae",
        "library": f"torch {torch.__version__}",
        "input": "robot car's x, y, heading, speed over 200 steps, per-channel standardised",
        "layers": [n_in, *VAE_HIDDEN, DIM],
        "epochs": epochs,
        "batch_size": VAE_BATCH,
        "learning_rate": VAE_LR,
        "final_loss": float(loss.item()),
        # Normalised MSE of decoding the latent mean: 0 perfect, 1 no better than the mean drive.
        "reconstruction_error": float(np.mean(residual**2) / np.mean(x_np**2)),
        "kl_per_dim": [float(v) for v in kl_per_dim],  # near 0 = a dimension the VAE left unused
        "normalisation": {"mean": [float(v) for v in mean], "std": [float(v) for v in std]},
    }
    return codes, info
