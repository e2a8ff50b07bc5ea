"""The loop-gain estimate (control.gain_estimate) against plants whose gain is known: a rigid inertia driven
through the first-order torque filter, integrated independently (scipy's adaptive Runge-Kutta on the
continuous equations, not the estimator's exact zero-order-hold matrices)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fbl_cli.control.gain_estimate import GainEstimate

TS, TAU, J, C = 7e-4, 6e-3, 5e-4, 0.05  # sample time [s], filter [s], model inertia [kg m^2], static torque [N m]


def commands(n: int, limit: float = math.inf) -> np.ndarray:
    """A held command sequence (the static torque, then a rich move-like pulse train), saturated at ``limit``."""
    k = np.arange(n)
    u = C + 3.0 * np.sin(2 * math.pi * k / 40) + 1.5 * np.sin(2 * math.pi * k / 13 + 0.4)
    return np.clip(u, -limit, limit)


def plant_response(gain: float, u: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """q at the samples of q'' = gain (T_f - C)/J, T_f' = (u - T_f)/TAU from rest at q = 0.3, T_f = C; u held over
    each sample; read ``delay`` late (linear interpolation, the rest before t = 0)."""
    def f(t, x, uk):
        return [x[1], gain * (x[2] - C) / J, (uk - x[2]) / TAU]

    x, out = np.array([0.3, 0.0, C]), []
    for uk in u:
        out.append(x.copy())
        x = solve_ivp(f, (0, TS), x, args=(uk,), method="RK45", rtol=1e-11, atol=1e-13).y[:, -1]
    q = np.array(out)[:, 0]
    t = np.arange(len(u)) * TS
    return np.interp(t - delay, t, q, left=0.3)


def estimate(q: np.ndarray, u: np.ndarray, start: float, end: float, bounds=(0.55, 2.2)) -> GainEstimate:
    est = GainEstimate(TAU, TS, start, end, bounds)
    for k, (qk, uk) in enumerate(zip(q, u)):
        est.advance(k * TS, qk, uk, J, C)
    return est


@pytest.mark.parametrize("gain", [0.55, 0.8, 1.0, 1.7])
def test_gain_of_a_plant_that_is_the_model_times_g(gain):
    u = commands(120)
    est = estimate(plant_response(gain, u), u, 10 * TS, 90 * TS)
    assert est.frozen and est.estimated
    assert est.raw == pytest.approx(gain, rel=1e-6)
    assert est.gain == pytest.approx(gain, rel=1e-6) and est.scale == pytest.approx(1 / gain, rel=1e-6)


def test_frozen_after_the_window_and_one_before_it():
    u = commands(120)
    q = plant_response(1.5, u)
    est = GainEstimate(TAU, TS, 10 * TS, 60 * TS, (0.55, 2.2))
    gains = []
    for k, (qk, uk) in enumerate(zip(q, u)):
        est.advance(k * TS, qk, uk, J, C)
        gains.append(est.gain)
    assert gains[59] == 1.0 and gains[60] == pytest.approx(1.5, rel=1e-6)
    assert gains[-1] == gains[60]  # frozen: later samples (not of this plant) change nothing
    est.advance(200 * TS, 99.0, 5.0, J, C)
    assert est.gain == gains[60]


def test_measurement_lag_error_is_second_order():
    """A measurement delay d is taken to first order by the velocity regressor (q(t - d) = q - d q'), so the
    estimate's error is O(d^2): on a move-like command (one 77 ms acceleration-braking cycle) 1 ms leaves it
    within 0.5 %, and doubling the delay multiplies the error by about 4 (3-5)."""
    u = C + 3.0 * np.sin(2 * math.pi * np.arange(140) / 110)
    errors = [abs(estimate(plant_response(1.2, u, delay=d), u, 10 * TS, 120 * TS).raw - 1.2) for d in (1e-3, 2e-3)]
    assert errors[0] < 0.005 * 1.2
    assert 3 < errors[1] / errors[0] < 5


def test_noise_spread_is_the_least_squares_prediction():
    """White noise sigma on q, 300 seeds: the estimates' mean is the gain and their standard deviation the
    least-squares sigma sqrt([(Phi^T Phi)^-1]_11) (within the sampling error of 300 draws, ~4 %)."""
    u = commands(120)
    q = plant_response(1.3, u)
    sigma = 5e-3
    rng = np.random.default_rng(1)
    raws = []
    for _ in range(300):
        est = estimate(q + sigma * rng.standard_normal(q.size), u, 10 * TS, 90 * TS, bounds=(0.01, 100))
        raws.append(est.raw)
    predicted = est.predicted_deviation(sigma)
    assert 0.005 < predicted < 0.2  # a test of something: the noise matters but does not swamp the estimate
    assert np.std(raws, ddof=1) == pytest.approx(predicted, rel=0.15)
    assert abs(np.mean(raws) - 1.3) < 4 * predicted / math.sqrt(300)


def test_bounded_under_saturation_and_noise():
    """Fed the saturated command the estimate is still the gain; a plant beyond the range is clipped to it, and
    noise that swamps the window never leaves it (nor a window with no motion: the gain stays 1)."""
    u = commands(120, limit=2.0)
    assert np.any(np.abs(u) == 2.0)
    assert estimate(plant_response(1.4, u), u, 10 * TS, 90 * TS).raw == pytest.approx(1.4, rel=1e-6)
    assert estimate(plant_response(4.0, u), u, 10 * TS, 90 * TS).gain == 2.2
    assert estimate(plant_response(0.3, u), u, 10 * TS, 90 * TS).gain == 0.55
    rng = np.random.default_rng(2)
    q = plant_response(1.0, u)
    for _ in range(20):
        g = estimate(q + 0.5 * rng.standard_normal(q.size), u, 10 * TS, 90 * TS).gain
        assert 0.55 <= g <= 2.2
    still = np.full(120, C)
    est = estimate(np.full(120, 0.3), still, 10 * TS, 90 * TS)
    assert est.frozen and not est.estimated and est.gain == 1.0


def test_a_gain_the_window_did_not_determine_is_reported_as_not_computed():
    """The run's ``loop_gain_estimate [-]`` is the estimate where the window's data determined one and nan (not
    computed) where they did not: no excitation (a command that never moves the model: all-zero regressors), or
    a run that stopped before the window's end (never frozen); the controller ran at gain 1 there, so its loop is
    analysed as built, and an estimated gain as frozen."""
    from types import SimpleNamespace

    from fbl_cli.control.gain_estimate import as_ran, estimate_metrics

    n = 400
    u = commands(n)
    idle = estimate(np.full(n, 0.3), np.full(n, C), 0.05, 0.2)  # the static torque only: nothing moves
    assert idle.frozen and not idle.estimated and idle.gain == 1.0
    short = estimate(plant_response(1.3, u[:100]), u[:100], 0.01, 0.2)  # stopped at 0.07 s, before the end
    assert not short.frozen and short.gain == 1.0
    done = estimate(plant_response(1.3, u), u, 0.01, 0.2)
    assert done.estimated and done.gain == pytest.approx(1.3, rel=1e-6)
    for est, said in ((idle, None), (short, None), (done, done.gain)):
        ctl = SimpleNamespace(gain_estimate=est, with_gain=lambda g: ("frozen at", g))
        value = estimate_metrics(ctl)["loop_gain_estimate [-]"]
        assert (math.isnan(value) and as_ran(ctl, {"loop_gain_estimate [-]": value}) is ctl) if said is None \
            else (value == said and as_ran(ctl, {"loop_gain_estimate [-]": value}) == ("frozen at", said))
    assert estimate_metrics(SimpleNamespace()) == {}


def test_a_clipped_or_missing_estimate_is_said_in_the_run_message():
    """An estimate outside ``gain_range`` is clipped, and the run's message says so with the least-squares value;
    one the window did not determine is said not computed; one within the range adds nothing."""
    from types import SimpleNamespace

    from fbl_cli.control.gain_estimate import estimate_warnings

    u = commands(120, limit=2.0)
    high = estimate(plant_response(4.0, u), u, 10 * TS, 90 * TS)
    (said,) = estimate_warnings(SimpleNamespace(gain_estimate=high))
    assert f"loop-gain estimate {high.raw:.3g} outside gain_range [0.55, 2.2], clipped to 2.2" in said
    assert high.raw == pytest.approx(4.0, rel=1e-6)
    idle = estimate(np.full(120, 0.3), np.full(120, C), 10 * TS, 90 * TS)
    assert estimate_warnings(SimpleNamespace(gain_estimate=idle)) == [
        "loop-gain estimate not computed: the controller ran at gain 1"]
    inside = estimate(plant_response(1.4, u), u, 10 * TS, 90 * TS)
    assert estimate_warnings(SimpleNamespace(gain_estimate=inside)) == []
    assert estimate_warnings(SimpleNamespace()) == []


def test_a_small_first_move_on_the_thesis_says_its_estimate_is_clipped():
    """On the nominal thesis plant (its true loop gain 1) a 0.2 rad first move is dominated by torques the rigid
    model lacks: the estimate falls below the range (0.50, review of the gain estimate) and the run says so."""
    from fbl_cli.control.run import run_control
    from fbl_cli.schema.load import load_study

    study = load_study("studies/thesis.yaml")
    steps = (study.control.steps[0].model_copy(update={"target": 0.2}),) + tuple(study.control.steps[1:])
    study = study.model_copy(update={"control": study.control.model_copy(update={"steps": steps})})
    run = run_control(study, names=["designed"], margins=False).runs[0]
    assert run.metrics["loop_gain_estimate [-]"] == 0.55
    assert "outside gain_range [0.55, 2.2], clipped to 0.55" in run.message
