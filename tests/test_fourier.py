"""Real Fourier basis (gearhbm.fourier): exact identities of the discrete transforms."""
import numpy as np
import pytest

from gearhbm import ConfigError
from gearhbm import fourier
SIZES = [(1, 3), (1, 8), (3, 7), (3, 16), (5, 11), (5, 64), (9, 19), (9, 256)]


def random_coefficients(R, rng, shape=()):
    return rng.standard_normal(shape + (2 * R + 1,))


def direct_evaluation(c, tau):
    """x(tau) = a0 + sum a_k cos(k tau) + b_k sin(k tau), term by term (independent of fourier.py)."""
    R = (len(c) - 1) // 2
    x = np.full_like(tau, c[0], dtype=float)
    for k in range(1, R + 1):
        x = x + c[2 * k - 1] * np.cos(k * tau) + c[2 * k] * np.sin(k * tau)
    return x


@pytest.mark.parametrize("R,Q", SIZES)
def test_synthesis_is_pointwise_evaluation(R, Q):
    rng = np.random.default_rng(R * 1000 + Q)
    c = random_coefficients(R, rng)
    tau = 2 * np.pi * np.arange(Q) / Q
    np.testing.assert_allclose(fourier.synthesis_matrix(R, Q) @ c, direct_evaluation(c, tau),
                               rtol=0, atol=1e-12)
    # evaluate() agrees off the sample grid too
    t_any = rng.uniform(-10, 10, 37)
    np.testing.assert_allclose(fourier.evaluate(c, t_any), direct_evaluation(c, t_any), rtol=0, atol=1e-12)


@pytest.mark.parametrize("R,Q", SIZES)
def test_round_trip_exact(R, Q):
    assert Q >= 2 * R + 1
    rng = np.random.default_rng(R * 7 + Q)
    c = random_coefficients(R, rng)
    E = fourier.synthesis_matrix(R, Q)
    A = fourier.analysis_matrix(R, Q)
    np.testing.assert_allclose(A @ (E @ c), c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(A @ E, np.eye(2 * R + 1), rtol=0, atol=1e-12)


@pytest.mark.parametrize("R,Q", [(3, 16), (5, 64)])
def test_analysis_of_lower_degree_polynomial_and_truncation(R, Q):
    """Analysis to R harmonics of a degree-R' signal (R' < Q/2) returns its first R harmonics."""
    rng = np.random.default_rng(3)
    Rbig = (Q - 1) // 2
    c = random_coefficients(Rbig, rng)
    x = direct_evaluation(c, fourier.sample_angles(Q))
    np.testing.assert_allclose(fourier.analysis_matrix(R, Q) @ x, c[: 2 * R + 1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("R", [1, 2, 4, 7])
def test_derivative_matrix_exact(R):
    rng = np.random.default_rng(R)
    c = random_coefficients(R, rng)
    D = fourier.derivative_matrix(R)
    tau = rng.uniform(0, 2 * np.pi, 50)
    # analytic derivative: sum k (-a_k sin(k tau) + b_k cos(k tau))
    dx = np.zeros_like(tau)
    for k in range(1, R + 1):
        dx += k * (-c[2 * k - 1] * np.sin(k * tau) + c[2 * k] * np.cos(k * tau))
    np.testing.assert_allclose(fourier.evaluate(D @ c, tau), dx, rtol=0, atol=1e-11)
    d2x = np.zeros_like(tau)
    for k in range(1, R + 1):
        d2x -= k**2 * (c[2 * k - 1] * np.cos(k * tau) + c[2 * k] * np.sin(k * tau))
    np.testing.assert_allclose(fourier.evaluate(D @ D @ c, tau), d2x, rtol=0, atol=1e-10)
    # D annihilates the mean and is skew-symmetric
    assert np.all(D[:, 0] == 0) and np.all(D[0, :] == 0)
    np.testing.assert_array_equal(D, -D.T)


def test_harmonic_orders():
    np.testing.assert_array_equal(fourier.harmonic_orders(3), [0, 1, 1, 2, 2, 3, 3])


@pytest.mark.parametrize("R,Q", [(1, 3), (3, 7), (3, 16), (4, 33), (9, 256)])
def test_coefficients_from_samples_equals_analysis_matrix(R, Q):
    rng = np.random.default_rng(R + 31 * Q)
    samples = rng.standard_normal((2, Q))   # arbitrary data, not only trigonometric polynomials
    got = fourier.coefficients_from_samples(samples, R)
    np.testing.assert_allclose(got, samples @ fourier.analysis_matrix(R, Q).T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fourier.coefficients_from_samples(samples[0], R),
                               fourier.analysis_matrix(R, Q) @ samples[0], rtol=0, atol=1e-12)


def test_coefficients_from_samples_refuses_too_few_samples():
    with pytest.raises(ValueError):
        fourier.coefficients_from_samples(np.zeros(6), 3)


@pytest.mark.parametrize("R,Q", [(1, 3), (2, 5), (3, 7), (3, 9), (3, 13), (3, 16), (4, 33), (5, 64)])
def test_product_operator_identity(R, Q):
    """vec(A diag(w) E) = T (analysis_matrix(2R, Q) w) for arbitrary samples w, also Q < 4R+1."""
    rng = np.random.default_rng(100 * R + Q)
    nc = 2 * R + 1
    T = fourier.product_operator(R)
    assert T.shape == (nc * nc, 4 * R + 1)
    A = fourier.analysis_matrix(R, Q)
    E = fourier.synthesis_matrix(R, Q)
    for _ in range(3):
        w = rng.standard_normal(Q)
        lhs = (A * w[None, :]) @ E
        rhs = (T @ (fourier.analysis_matrix(2 * R, Q) @ w)).reshape(nc, nc)
        np.testing.assert_allclose(rhs, lhs, rtol=0, atol=1e-12)


def test_product_operator_of_constant_is_identity():
    R = 4
    w = np.zeros(4 * R + 1)
    w[0] = 2.5
    np.testing.assert_allclose(fourier.product_operator(R) @ w, 2.5 * np.eye(2 * R + 1).ravel(), atol=1e-15)


def test_amplitudes():
    c = np.array([7.0, 3.0, 4.0, 0.0, -2.0, 5.0, 12.0])
    np.testing.assert_allclose(fourier.amplitudes(c), [5.0, 2.0, 13.0])
    # along the last axis of a stack; a phase shift keeps the amplitude
    rng = np.random.default_rng(0)
    R = 3
    c = random_coefficients(R, rng)
    shift = 0.7
    tau = fourier.sample_angles(64)
    c_shift = fourier.analysis_matrix(R, 64) @ fourier.evaluate(c, tau + shift)
    np.testing.assert_allclose(fourier.amplitudes(np.stack([c, c_shift])),
                               np.stack([fourier.amplitudes(c)] * 2), rtol=1e-12)
    assert fourier.amplitudes(np.zeros((2, 5, 7))).shape == (2, 5, 3)


@pytest.mark.parametrize("R,Q", [(3, 6), (3, 0), (1, 2), (5, 10)])
def test_check_sizes_refuses_too_few_time_points(R, Q):
    with pytest.raises(ConfigError) as ei:
        fourier.check_sizes(R, Q)
    assert ei.value.field == "hbm.time_points"
    assert "hbm.time_points" in str(ei.value)


@pytest.mark.parametrize("R", [0, -1, 2.0, True, "3"])
def test_check_sizes_refuses_bad_harmonics(R):
    with pytest.raises(ConfigError) as ei:
        fourier.check_sizes(R, 64)
    assert ei.value.field == "hbm.harmonics"


def test_check_sizes_accepts_minimum():
    fourier.check_sizes(3, 7)
    fourier.check_sizes(np.int64(2), np.int64(5))
