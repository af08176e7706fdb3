"""The GA cost's stacked tails (mjquad.tuning.tails) against the one-at-a-time HoldLinearisation.tail, bit for bit,
and the reference rows a BatchReuse keeps between a tuning cost's calls against freshly computed ones."""
import numpy as np
import pytest

from mjquad.references import state_at
from mjquad.sim.loop import reference_rows, references
from mjquad.sim.many import BatchReuse
from mjquad.tuning.cost import _HOLD, _HOLD_CHANNELS, HoldLinearisation, TuningProblem, _gramian
from mjquad.tuning.tails import StackedTails, gramians

DEFAULTS = np.array([6.0, 6.0, 6.0, 6.0, 3.0, 3.0, 2.0, 2.0])


def _doublings(A: np.ndarray) -> int:
    """How many doublings _gramian takes for A (its stopping rule, counted)."""
    Ak = A.copy()
    for i in range(64):
        Ak = Ak @ Ak
        if not np.abs(Ak).max() > 1e-18:
            return i + 1
    return 64


def _runs(lin: HoldLinearisation, holds: list, seed: int):
    """M runs' (hold index, A, X_end, w_end, history_end): real hold matrices of random gains, the same scaled to
    other spectral radii (fewer or more doublings, unstable), a nilpotent one (radius 0), one whose powers overflow
    to inf and NaN, and an end state that is NaN."""
    rng = np.random.default_rng(seed)
    H, n = len(holds), lin.n
    As, hold = [], []
    for j in range(4):
        k = DEFAULTS * 10.0 ** rng.uniform(-0.3, 0.3, 8)
        A = lin.matrix(k, holds[j % H])
        for c in (1.0, 0.5, 0.9, 0.2, 1.01, 1.5):
            As.append(A * c)
            hold.append(j % H)
    As.append(np.triu(rng.normal(size=(n, n)), 1))                    # nilpotent: spectral radius 0
    As.append(0.5 * np.eye(n) + 1e200 * np.eye(n, k=1))               # stable, its powers overflow
    As.append(As[0].copy())                                           # the end state below is NaN
    hold += [0, 1 % H, 0]
    M = len(As)
    hold = np.array(hold)
    X_end = np.array([holds[h] for h in hold]) + 1e-2 * rng.normal(size=(M, 12))
    X_end[-1, 3] = np.nan
    w_end = lin.trim(holds[0]) * (1.0 + 1e-2 * rng.normal(size=(M, 4)))
    hist = None
    if lin.n_hist:
        hist = np.array([lin.params.to_commands(w) for w in w_end])[:, :, None] * (
            1.0 + 1e-3 * rng.normal(size=(M, 4, lin.n_hist)))
    return hold, np.array(As), X_end, w_end, hist


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                            "ignore:invalid value encountered:RuntimeWarning")   # the run whose powers overflow
@pytest.mark.parametrize("model", [None, "assets/crazyflie21.xml"])
def test_the_stacked_tails_are_the_one_at_a_time_tails_bit_for_bit(model):
    """StackedTails = HoldLinearisation.tail run by run (tail and growth, bit for bit): stable holds taking from 3
    to 15 doublings, unstable ones (NaN tail, growth >= 0), spectral radius 0 (growth -inf), powers that overflow,
    a NaN end state; the default vehicle and the Crazyflie, whose actuator delay buffers enter the tail; the whole
    stack and a subset in another order. A hold matrix that is not finite raises as the one-at-a-time tail does."""
    problem = TuningProblem(model=model, step_size=1.0 if model is None else 0.25)
    lin = HoldLinearisation(problem, problem.rate(0.001))
    holds = [state_at(sc.reference, problem.horizon) for sc in problem.runs()]
    hold, A, X_end, w_end, hist = _runs(lin, holds, seed=1 if model is None else 2)
    stacked = StackedTails(lin, holds, hold=_HOLD, channels=_HOLD_CHANNELS)
    counts = {_doublings(a) for a in A}
    assert len(counts) >= 5 and max(counts) >= 12, counts          # the runs stop at many different iterations
    for order in (np.arange(len(A)), np.random.default_rng(0).permutation(len(A))[:9]):
        tail, growth = stacked(hold[order], X_end[order], w_end[order], A[order],
                               None if hist is None else hist[order])
        for m, v in enumerate(order):
            t1, g1 = lin.tail(DEFAULTS, holds[hold[v]], X_end[v], w_end[v], None if hist is None else hist[v],
                              A=A[v])
            np.testing.assert_array_equal(tail[m], t1)
            assert growth[m] == g1 or (np.isnan(growth[m]) and np.isnan(g1)), (v, growth[m], g1)
    tail, growth = stacked(hold, X_end, w_end, A, hist)
    rho = np.abs(np.linalg.eigvals(A)).max(axis=-1)
    assert np.isnan(tail[rho >= 1.0]).all() and (growth[rho >= 1.0] >= 0).all() and (rho >= 1.0).sum() >= 8
    assert np.isfinite(tail[:-3][rho[:-3] < 1.0]).all() and np.isneginf(growth[-3]) and np.isnan(tail[-1]).all()
    bad = A.copy()
    bad[2, 0, 0] = np.nan
    with pytest.raises(np.linalg.LinAlgError):
        lin.tail(DEFAULTS, holds[hold[2]], X_end[2], w_end[2], None if hist is None else hist[2], A=bad[2])
    with pytest.raises(np.linalg.LinAlgError):
        stacked(hold, X_end, w_end, bad, hist)


def test_the_stacked_gramians_stop_each_run_where_the_one_at_a_time_gramian_stops():
    """gramians = _gramian of each pair, bit for bit, whatever max_doublings cuts: runs that stop early, late or
    at the cap, and a scaled shift (A e_i = 1e-10 e_(i+1)) that stops after one doubling, where G[2, 2] is still
    0: a stack that doubled every run until the slowest one stops would give it the A^2 S0 A'^2 term, 1e-40."""
    rng = np.random.default_rng(5)
    n = 12
    A = np.array([c * np.linalg.qr(rng.normal(size=(n, n)))[0] for c in (0.1, 0.5, 0.9, 0.99, 0.999, 0.0)]
                 + [1e-10 * np.eye(n, k=-1)])
    S0 = np.array([np.outer(d, d) for d in rng.normal(size=(len(A), n))])
    S0[-1] = np.outer(np.eye(n)[0], np.eye(n)[0])
    assert len({_doublings(a) for a in A}) == 6             # 1 (the zero matrix and the shift) to 16
    assert _gramian(A[-1], S0[-1])[2, 2] == 0.0
    for cap in (1, 3, 8, 64):
        G = gramians(A, S0, max_doublings=cap)
        for m in range(len(A)):
            np.testing.assert_array_equal(G[m], _gramian(A[m], S0[m], max_doublings=cap))


def test_the_kept_reference_rows_are_the_fresh_ones():
    """BatchReuse.reference_rows: the rows of the same reference objects on the same times are kept (read-only,
    equal to fresh ones); other objects, another order, other times or another count are computed again."""
    problem = TuningProblem()
    runs = problem.runs()
    t = np.arange(501) * 0.002
    fns = references(runs * 3, 12)[0]
    reuse = BatchReuse()
    first = reuse.reference_rows(fns, t, 12)
    np.testing.assert_array_equal(first, reference_rows(fns, t, 12))
    again = reuse.reference_rows(list(fns), t.copy(), 12)
    assert again is first and not again.flags.writeable
    np.testing.assert_array_equal(again, reference_rows(fns, t, 12))
    for other, tt, N in ((fns[::-1], t, 12), (references(TuningProblem().runs() * 3, 12)[0], t, 12),
                         (fns, t + 0.5, 12), (fns[:1], t, 1), (fns[:1], t, 3)):
        rows = reuse.reference_rows(other, tt, N)
        assert rows is not first
        np.testing.assert_array_equal(rows, reference_rows(other, tt, N))
    assert not np.array_equal(reuse.reference_rows(fns[::-1], t, 12), first)
