"""The Ornstein-Uhlenbeck exploration noise is the AR(1) chain its own discretization says
(ddpg/algorithm/noise.py):

    x_{t+1} = x_t + theta (mu - x_t) dt + sigma sqrt(dt) eps_t,   mu = 0, eps_t ~ N(0, 1),

that is x_{t+1} = phi x_t + s eps_t with phi = 1 - theta dt and s = sigma sqrt(dt). Its lag-1
coefficient is phi, its stationary variance gamma0 = s^2 / (1 - phi^2) = sigma^2 dt / (1 - (1 -
theta dt)^2) = sigma^2 / (theta (2 - theta dt)), about sigma^2 / (2 theta) for a small dt, and
its mean is mu. An explosive chain (phi > 1), one without drift (phi = 1, a random walk) or one
that reverts to another mean fails here; a lag-1 autocorrelation above 0.95 alone
(test_agent.py::test_ou_noise_is_correlated_and_gaussian_is_not) cannot tell them apart.

Each tolerance is 5 standard errors of the estimate, from the asymptotic variances of an
AR(1) chain (N values after burn-in, pooled over independent chains; mu = 0 is known):

- sample mean: Var = gamma0 (1 + phi) / ((1 - phi) N)  (the long-run variance over N);
- mean square (the variance about mu): Var = 2 gamma0^2 (1 + phi^2) / ((1 - phi^2) N)
  (Bartlett: (2 / N) sum_k gamma_k^2 with gamma_k = gamma0 phi^|k|); its square root, the
  standard deviation, has SE = SE(variance) / (2 sd) (delta method);
- least-squares lag-1 coefficient sum x_t x_{t+1} / sum x_t^2: Var = (1 - phi^2) / N;
- the one-step residual x_{t+1} - phi x_t, i.i.d. N(0, s^2): its sd has SE = s / sqrt(2 N).
"""

import math

import numpy as np
import pytest

from ddpg.algorithm.noise import OrnsteinUhlenbeckNoise, make_noise
from ddpg.configuration.models import NoiseConfig

SE_TOLERANCE = 5.0


def chains(sigma: float, theta: float, dt: float, members: int, burn: int, steps: int) -> np.ndarray:
    """(steps, members) values of ``members`` independent OU chains (one action dimension
    each), from 0 after ``burn`` steps, drawn by the code's own noise with seed 0."""
    noise = make_noise(NoiseConfig(kind="ou", sigma=sigma, theta=theta, dt=dt), members, np.random.default_rng(0))
    assert isinstance(noise, OrnsteinUhlenbeckNoise)
    for _ in range(burn):
        noise()
    return np.stack([noise() for _ in range(steps)])


# (sigma, theta, dt, burn, steps): the paper presets' one step per env step (lillicrap2015-*:
# phi = 0.85), and the code's default dt of 1e-2 (phi = 0.9985, mixing over ~670 steps). The
# burn-in leaves E[x^2] at gamma0 (1 - phi^(2 burn)): 1 - 3e-28 and 1 - 3e-7 of it.
CASES = {"paper dt=1": (0.2, 0.15, 1.0, 200, 20_000), "default dt=1e-2": (0.1, 0.15, 1e-2, 5_000, 20_000)}


@pytest.mark.parametrize("sigma, theta, dt, burn, steps", CASES.values(), ids=CASES.keys())
def test_ou_matches_its_discretizations_stationary_law(sigma, theta, dt, burn, steps):
    members = 100
    xs = chains(sigma, theta, dt, members, burn, steps)
    phi, s = 1.0 - theta * dt, sigma * math.sqrt(dt)
    gamma0 = s * s / (1.0 - phi * phi)
    assert gamma0 == pytest.approx(sigma**2 / (theta * (2.0 - theta * dt)))
    n = xs.size  # values pooled over the independent chains
    pairs = (steps - 1) * members

    # Mean-reverting to mu = 0.
    se_mean = math.sqrt(gamma0 * (1.0 + phi) / ((1.0 - phi) * n))
    assert abs(xs.mean()) < SE_TOLERANCE * se_mean, (xs.mean(), se_mean)

    # Stationary standard deviation sqrt(gamma0) (about sigma / sqrt(2 theta) for a small dt).
    sd = math.sqrt(gamma0)
    se_sd = math.sqrt(2.0 * gamma0**2 * (1.0 + phi**2) / ((1.0 - phi**2) * n)) / (2.0 * sd)
    assert abs(math.sqrt(np.mean(xs**2)) - sd) < SE_TOLERANCE * se_sd, (math.sqrt(np.mean(xs**2)), sd, se_sd)

    # Lag-1 coefficient 1 - theta dt.
    phi_hat = float(np.sum(xs[:-1] * xs[1:]) / np.sum(xs[:-1] ** 2))
    se_phi = math.sqrt((1.0 - phi * phi) / pairs)
    assert abs(phi_hat - phi) < SE_TOLERANCE * se_phi, (phi_hat, phi, se_phi)

    # One-step innovations of sd sigma sqrt(dt).
    residual_sd = float(np.sqrt(np.mean((xs[1:] - phi * xs[:-1]) ** 2)))
    assert abs(residual_sd - s) < SE_TOLERANCE * s / math.sqrt(2.0 * pairs), (residual_sd, s)


def test_without_diffusion_the_process_decays_to_its_mean_by_one_minus_theta_dt_a_step():
    """sigma = 0: exactly x_k = (1 - theta dt)^k x_0, towards mu = 0 from either side; a reset
    puts it back at mu."""
    theta, dt = 0.15, 1.0
    noise = make_noise(NoiseConfig(kind="ou", sigma=0.0, theta=theta, dt=dt), 2, np.random.default_rng(0))
    start = np.array([1.0, -2.0])
    noise.load_state(start.tolist())
    values = np.stack([noise() for _ in range(30)])
    expected = np.stack([start * (1.0 - theta * dt) ** k for k in range(1, 31)])
    np.testing.assert_allclose(values, expected, rtol=1e-12, atol=0)
    assert abs(values[-1]).max() < 0.02 * abs(start).max()  # (0.85)^30 = 0.0076
    noise.reset()
    assert noise.state() == [0.0, 0.0]
