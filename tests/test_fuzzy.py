"""The Table 2 fuzzy scheduler (MODEL_AND_CONTROL.md §7) and its compiled evaluator, against skfuzzy itself."""
import numba
import numpy as np
import pytest
from skfuzzy import control as ctrl

from mjquad.controllers import schedule
from mjquad.errors import InputError
from mjquad.tuning import fuzzy

# Table 2 as printed in MODEL_AND_CONTROL.md §7 (rows = rho / x(6), columns = sigma / x(5), order S MS MB B),
# transcribed independently of fuzzy.TABLE2.
TABLE2_AS_PRINTED = (
    ("B", "MB", "MS", "MS"),
    ("MB", "MS", "S", "S"),
    ("MS", "S", "S", "S"),
    ("MS", "S", "S", "S"),
)
THIRDS = (0.0, 1 / 3, 2 / 3, 1.0)


@pytest.fixture(scope="module")
def sched():
    return fuzzy.FuzzyGainScheduler()


def _corner_points(h):
    """Half-cell diagonal offsets around every (i/3, j/3): where the interpolation error peaks."""
    pts = [(a + dx, b + dy) for a in THIRDS for b in THIRDS for dx in (-h / 2, h / 2) for dy in (-h / 2, h / 2)]
    return np.clip(np.array(pts), 0.0, 1.0)


# --- the system definition ------------------------------------------------------------------------------


def test_rule_base_read_back_equals_table2(sched):
    assert fuzzy.rules_from_system(sched.system) == TABLE2_AS_PRINTED
    assert fuzzy.TABLE2 == TABLE2_AS_PRINTED


def test_rules_from_system_rejects_an_incomplete_rule_base(sched):
    with pytest.raises(ValueError, match="expected 16 rules"):
        fuzzy.rules_from_system(ctrl.ControlSystem(list(sched.system.rules)[:15]))


def test_inference_operators_are_min_max_centroid(sched):
    rules = list(sched.system.rules)
    assert len(rules) == 16
    assert all(r.and_func is np.fmin for r in rules)
    (out,) = tuple(sched.system.consequents)
    assert out.accumulation_method is ctrl.accumulation_max
    assert out.defuzzify_method == "centroid"


def test_membership_functions_are_the_section7_formulas(sched):
    formulas = {
        "S": lambda u: np.maximum(0, 1 - 3 * u),
        "MS": lambda u: np.maximum(0, np.minimum(3 * u, 2 - 3 * u)),
        "MB": lambda u: np.maximum(0, np.minimum(3 * u - 1, 3 - 3 * u)),
        "B": lambda u: np.maximum(0, np.minimum(1, 3 * u - 2)),
    }
    variables = list(sched.system.antecedents) + list(sched.system.consequents)
    assert sorted(v.label for v in variables) == ["rho", "sigma", "y"]
    for var in variables:
        u = var.universe
        assert u[0] == 0.0 and u[-1] == 1.0 and np.any(np.isclose(u, 1 / 3)) and np.any(np.isclose(u, 2 / 3))
        assert tuple(var.terms) == fuzzy.TERMS
        for name, f in formulas.items():
            np.testing.assert_allclose(var[name].mf, f(u), atol=1e-12)


# --- spot values, range, monotonicity ---------------------------------------------------------------------

SPOTS = [  # (sigma, rho, y* closed form or None, mu as quoted in §7, tolerance on the quote)
    (1.0, 0.0, 1 / 3, 1.0, 1e-9),       # at rest on target: only MS fires
    (0.0, 0.0, 8 / 9, 1.834, 1e-3),     # far and slow: centroid of B = (2/3 + 1 + 1)/3
    (0.5, 0.0, 0.5, 1.25, 1e-9),        # MB and MS clipped at 0.5, symmetric about 1/2
    (0.5, 0.5, None, 0.940, 5e-4),
    (1 / 3, 0.0, 2 / 3, 1.5, 1e-9),     # only MB fires: centroid 2/3
    (1.0, 1.0, 1 / 9, 0.666, 1e-3),     # near and fast: centroid of S
]


@pytest.mark.parametrize("sigma, rho, y_exact, mu_quoted, tol", SPOTS)
def test_spot_values_of_section7(sched, sigma, rho, y_exact, mu_quoted, tol):
    y_ref = float(fuzzy.skfuzzy_reference(sched.system, sigma, rho))
    y = sched.evaluate(sigma, rho)
    mu = sched.multiplier(sigma, rho)
    assert mu == pytest.approx(mu_quoted, abs=tol)
    assert mu == pytest.approx(0.5 + 1.5 * y, abs=1e-15)
    assert y == pytest.approx(y_ref, abs=1e-5)
    if y_exact is not None:
        assert y == pytest.approx(y_exact, abs=1e-6)
        assert y_ref == pytest.approx(y_exact, abs=1e-5)


def test_mu_is_one_at_rest_on_target(sched):
    assert sched.multiplier(1.0, 0.0) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(sched.raw_multipliers(np.zeros(4), np.zeros(4)), 1.0, atol=1e-12)


def test_output_range_is_one_ninth_to_eight_ninths(sched):
    g = np.linspace(0.0, 1.0, 401)
    y = sched.evaluate(*np.meshgrid(g, g))
    assert y.min() >= 1 / 9 - 1e-9 and y.max() <= 8 / 9 + 1e-9
    assert y.min() == pytest.approx(1 / 9, abs=1e-9) and y.max() == pytest.approx(8 / 9, abs=1e-9)
    assert np.all(sched.table >= 1 / 9 - 1e-9) and np.all(sched.table <= 8 / 9 + 1e-9)


def test_monotonicity_implied_by_the_rules(sched):
    # At rho = 0 only rho=S fires (mu_S(0) = 1), so row S of Table 2, (B, MB, MS, MS), applies alone:
    # on sigma in [0, 1/3] the firing moves from B (cut 1-3 sigma) to MB (cut 3 sigma), on [1/3, 2/3] from
    # MB to MS, so y* strictly decreases on [0, 2/3]; on [2/3, 1] both firing columns give MS, and the
    # centroid of a clipped MS (symmetric about 1/3) is 1/3 whatever the cut. Column S equals row S, so
    # the same profile holds along rho at sigma = 0. Hence mu never increases along either line.
    t = np.linspace(0.0, 1.0, 601)
    for y in (sched.evaluate(t, 0.0), sched.evaluate(0.0, t)):
        dy = np.diff(y)
        # tolerance: the flat part is 1/3 only up to ~1e-7 (the output universe is sampled, see
        # test_table_nodes_agree_with_control_system_simulation); real decreases are >= 1e-5 per step
        assert np.all(dy <= 1e-6)
        assert np.all(dy[t[1:] <= 2 / 3 - 1e-9] < 0.0)
        np.testing.assert_allclose(y[t >= 2 / 3], 1 / 3, atol=1e-6)
    coarse = np.linspace(0.0, 1.0, 31)
    ref = fuzzy.skfuzzy_reference(sched.system, coarse, 0.0)
    assert np.all(np.diff(ref) <= 1e-9)
    np.testing.assert_allclose(fuzzy.skfuzzy_reference(sched.system, 0.0, coarse), ref, atol=1e-9)


def test_surface_is_symmetric_because_table2_is(sched):
    assert TABLE2_AS_PRINTED == tuple(zip(*TABLE2_AS_PRINTED))
    np.testing.assert_allclose(sched.table, sched.table.T, atol=1e-12)
    rng = np.random.default_rng(3)
    a, b = rng.random(200), rng.random(200)
    np.testing.assert_allclose(sched.evaluate(a, b), sched.evaluate(b, a), atol=1e-12)


# --- the compiled evaluator against skfuzzy ---------------------------------------------------------------


def test_table_nodes_agree_with_control_system_simulation(sched):
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, sched.grid.size, size=(2, 300))
    i[:4], j[:4] = [0, 0, -1, -1], [0, -1, 0, -1]
    ref = fuzzy.skfuzzy_reference(sched.system, sched.grid[j], sched.grid[i])
    assert np.abs(sched.table[i, j] - ref).max() < 1e-5


def test_dense_agreement_with_skfuzzy_including_edges_and_breakpoints(sched):
    h = 1.0 / (sched.grid.size - 1)
    special = [1 / 6, 1 / 3, 1 / 2, 2 / 3, 5 / 6, 1e-3, 1 / 3 - 1e-3, 1 / 3 + 1e-3, 2 / 3 - 1e-3, 2 / 3 + 1e-3,
               1 - 1e-3]
    axis = np.union1d(np.linspace(0.0, 1.0, 41), special)
    S, R = np.meshgrid(axis, axis)
    rng = np.random.default_rng(1)
    extra = np.vstack([rng.random((400, 2)), _corner_points(h)])
    s = np.concatenate([S.ravel(), extra[:, 0]])
    r = np.concatenate([R.ravel(), extra[:, 1]])
    dev = np.abs(sched.evaluate(s, r) - fuzzy.skfuzzy_reference(sched.system, s, r))
    print(f"max |y*_fast - y*_skfuzzy| over {s.size} points: {dev.max():.2e}")
    assert dev.max() < 3e-3


def test_interpolation_error_against_the_node_evaluator(sched):
    # The node evaluator is checked against skfuzzy above; here it is the oracle for the interpolation.
    fine = np.linspace(0.0, 1.0, 241)
    err = np.abs(sched.evaluate(*np.meshgrid(fine, fine)) - fuzzy.evaluate_grid(sched.system, fine, fine))
    h = 1.0 / (sched.grid.size - 1)
    worst = 0.0
    for c in _corner_points(4 * h)[::4]:
        local_s = np.clip(np.linspace(c[0] - 2 * h, c[0] + 2 * h, 33), 0, 1)
        local_r = np.clip(np.linspace(c[1] - 2 * h, c[1] + 2 * h, 33), 0, 1)
        local = np.abs(sched.evaluate(*np.meshgrid(local_s, local_r))
                       - fuzzy.evaluate_grid(sched.system, local_s, local_r))
        worst = max(worst, local.max())
    print(f"interpolation error: grid {err.max():.2e}, around breakpoints {worst:.2e}")
    assert max(err.max(), worst) < 1e-3
    # the interpolant passes through the nodes
    G, H = np.meshgrid(sched.grid, sched.grid)
    np.testing.assert_allclose(sched.evaluate(G, H), sched.table, atol=1e-12)


def test_lut_eval_is_callable_from_other_kernels(sched):
    @numba.njit
    def loop(table, s, r):
        acc = 0.0
        for m in range(s.size):
            acc += schedule.y_to_mu(schedule.lut_eval(table, s[m], r[m]))
        return acc

    s, r = np.array([1.0, 0.0, 0.5]), np.array([0.0, 0.0, 0.0])
    assert loop(sched.table, s, r) == pytest.approx(1.0 + 0.5 + 1.5 * 8 / 9 + 1.25, abs=1e-9)


# --- shapes, clipping, inputs, smoothing ----------------------------------------------------------------


def test_scalar_and_array_shapes(sched):
    assert isinstance(sched.evaluate(0.2, 0.7), float)
    assert isinstance(sched.evaluate(np.float64(0.2), np.array(0.7)), float)
    assert sched.evaluate(np.full(3, 0.2), 0.7).shape == (3,)
    grid = sched.evaluate(np.linspace(0, 1, 4)[None, :], np.linspace(0, 1, 5)[:, None])
    assert grid.shape == (5, 4)
    assert grid[2, 1] == sched.evaluate(1 / 3, 0.5)
    assert sched.multiplier(np.zeros((2, 3)), np.zeros((2, 3))).shape == (2, 3)
    assert np.isnan(sched.evaluate(np.nan, 0.5)) and np.isnan(sched.evaluate(np.array([0.5, np.nan]), 0.1)[1])


def test_evaluate_clips_inputs_to_the_unit_square(sched):
    assert sched.evaluate(-1.0, 2.0) == sched.evaluate(0.0, 1.0)
    assert sched.evaluate(5.0, -3.0) == sched.evaluate(1.0, 0.0)


def test_inputs_definitions_and_clipping():
    sched = fuzzy.FuzzyGainScheduler(E=(1.0, 1.0, 0.5, 2.0), D=(2.0, 2.0, 2.0, 1.0))
    e = np.array([0.25, -3.0, 0.1, -1.0])
    edot = np.array([1.0, -1.0, 10.0, -0.25])
    sigma, rho = sched.inputs(e, edot)
    np.testing.assert_allclose(sigma, [0.75, 0.0, 0.8, 0.5], atol=1e-15)
    np.testing.assert_allclose(rho, [0.5, 0.5, 1.0, 0.25], atol=1e-15)
    err = fuzzy.FuzzyGainScheduler(E=(1.0, 1.0, 0.5, 2.0), mode="error")
    np.testing.assert_allclose(err.inputs(e, edot)[0], [0.25, 1.0, 0.2, 0.5], atol=1e-15)
    batch = sched.inputs(np.tile(e, (2, 3, 1)), np.tile(edot, (2, 3, 1)))
    assert batch[0].shape == batch[1].shape == (2, 3, 4)
    np.testing.assert_array_equal(batch[0][1, 2], sigma)
    # e = E, edot = 0 on every channel: sigma = 0, rho = 0, mu = 0.5 + 1.5 * 8/9
    np.testing.assert_allclose(sched.raw_multipliers(sched.E, np.zeros(4)), 0.5 + 1.5 * 8 / 9, atol=1e-6)
    np.testing.assert_allclose(sched.raw_multipliers(sched.E / 2, np.zeros(4)), 1.25, atol=1e-9)


@pytest.mark.parametrize("kwargs", [{"E": (1.0, 1.0, 1.0)}, {"D": (2.0, 0.0, 2.0, 1.0)},
                                    {"E": (1.0, np.nan, 1.0, 1.0)}, {"tau": 0.0}, {"mode": "fast"},
                                    {"cells_per_third": 63}])
def test_bad_options_raise_input_error(kwargs):
    with pytest.raises(InputError):
        fuzzy.FuzzyGainScheduler(**kwargs)


def test_inputs_need_four_channels(sched):
    with pytest.raises(InputError, match="last axis of 4"):
        sched.inputs(np.zeros(3), np.zeros(3))


def test_smooth_is_the_exact_first_order_hold_solution():
    tau, dt = 0.02, 0.002
    assert schedule.smooth(1.3, 1.3, dt, tau) == 1.3
    assert schedule.smooth(1.0, 2.0, tau, tau) == pytest.approx(1.0 + (1 - np.exp(-1.0)), abs=1e-15)
    # n held steps equal the continuous solution mu_raw + (mu0 - mu_raw) exp(-t/tau)
    mu = np.array([1.0, 1.8, 0.7])
    raw = np.array([1.5, 0.7, 0.7])
    for _ in range(25):
        mu = schedule.smooth(mu, raw, dt, tau)
    expected = raw + (np.array([1.0, 1.8, 0.7]) - raw) * np.exp(-25 * dt / tau)
    np.testing.assert_allclose(mu, expected, atol=1e-13)
    # two steps of dt equal one of 2 dt; the rate is the derivative at dt -> 0
    assert schedule.smooth(schedule.smooth(1.0, 2.0, dt, tau), 2.0, dt, tau) == pytest.approx(
        schedule.smooth(1.0, 2.0, 2 * dt, tau), abs=1e-14)
    eps = 1e-7
    assert (schedule.smooth(1.0, 2.0, eps, tau) - 1.0) / eps == pytest.approx(
        schedule.smooth_rate(1.0, 2.0, tau), rel=1e-5)
    assert schedule.smooth_rate(1.0, 2.0, tau) == pytest.approx(50.0)


def test_scheduler_keeps_its_options():
    sched = fuzzy.FuzzyGainScheduler(tau=0.9, compensate=True)
    assert sched.tau == 0.9 and sched.compensate and sched.mode == "progress" and not sched.error_mode
    np.testing.assert_array_equal(sched.D, [2.0, 2.0, 2.0, 1.0])
    assert sched.table.shape == (sched.grid.size, sched.grid.size) == (3 * fuzzy.LUT_CELLS_PER_THIRD + 1,) * 2


def test_bench_reports_speed_and_deviation():
    from mjquad.bench.fuzzy import fuzzy_bench
    out = fuzzy_bench(grid=11, calls=20)
    assert {"speedup_vs_skfuzzy", "max_abs_dev", "skfuzzy_us_per_call", "fast_us_per_call",
            "table_build_s"} <= set(out)
    assert out["dense_points"] == 13 ** 2
    assert 0.0 <= out["max_abs_dev"] < 3e-3 and out["max_abs_dev_timed_inputs"] < 3e-3
    assert out["speedup_vs_skfuzzy"] == pytest.approx(out["skfuzzy_us_per_call"] / out["fast_us_per_call"])


def test_table_does_not_depend_on_the_blas_thread_count():
    """Dask workers run with OPENBLAS_NUM_THREADS=1; the compiled table must be the same bits there."""
    import os
    import subprocess
    import sys

    code = ("import hashlib; from mjquad.tuning.fuzzy import FuzzyGainScheduler; "
            "print(hashlib.sha256(FuzzyGainScheduler().table.tobytes()).hexdigest())")
    digests = set()
    for threads in ("1", "2"):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=threads, OMP_NUM_THREADS=threads)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        digests.add(out.stdout.strip())
    assert len(digests) == 1
