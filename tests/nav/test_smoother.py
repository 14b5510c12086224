"""The closed-loop RTS pass equals the textbook RTS on a linear system."""

import numpy as np

from sinsnav.nav.smoother import rts_backward


def test_feedback_rts_matches_open_loop_rts():
    rng = np.random.default_rng(3)
    n, m, steps = 4, 2, 60
    phi = np.eye(n) + 0.05 * rng.normal(size=(n, n))
    Q = np.diag(rng.uniform(0.01, 0.1, n))
    H = rng.normal(size=(m, n))
    R = np.eye(m) * 0.3
    P0 = np.eye(n)
    x_true = rng.normal(size=n)
    zs = []
    for _ in range(steps):
        zs.append(H @ x_true + rng.normal(size=m) * np.sqrt(0.3))
        x_true = phi @ x_true + rng.multivariate_normal(np.zeros(n), Q)
    # textbook filter + RTS (state estimated directly), update at every step
    xf, Pf, xp, Pp = [], [], [], []
    x, P = np.zeros(n), P0.copy()
    for k in range(steps):
        xp.append(x.copy())
        Pp.append(P.copy())
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (zs[k] - H @ x)
        P = (np.eye(n) - K @ H) @ P
        xf.append(x.copy())
        Pf.append(P.copy())
        x, P = phi @ x, phi @ P @ phi.T + Q
    xs, Ps = [None] * steps, [None] * steps
    xs[-1], Ps[-1] = xf[-1], Pf[-1]
    for k in range(steps - 2, -1, -1):
        C = Pf[k] @ phi.T @ np.linalg.inv(Pp[k + 1])
        xs[k] = xf[k] + C @ (xs[k + 1] - xp[k + 1])
        Ps[k] = Pf[k] + C @ (Ps[k + 1] - Pp[k + 1]) @ C.T
    # closed loop: nominal xbar carries the estimate, the filter estimates e = xbar - x
    nominal, dxs, ppost, pprior = [], [], [], []
    xbar, P = np.zeros(n), P0.copy()
    for k in range(steps):
        pprior.append(P.copy())
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        nu = H @ xbar - zs[k]  # predicted minus measured
        dx = K @ nu
        IKH = np.eye(n) - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        xbar = xbar - dx
        nominal.append(xbar.copy())
        dxs.append(dx)
        ppost.append(P.copy())
        xbar, P = phi @ xbar, phi @ P @ phi.T + Q
    phis = np.repeat(phi[None], steps, 0)
    es, pss = rts_backward(phis, np.array(pprior), np.array(ppost), np.array(dxs))
    smoothed = np.array(nominal) - es
    np.testing.assert_allclose(smoothed, np.array(xs), atol=1e-9)
    np.testing.assert_allclose(pss, np.array(Ps), atol=1e-9)
    # the smoothed covariance is never larger than the filtered one
    for k in range(steps):
        assert np.all(np.linalg.eigvalsh(np.array(ppost)[k] - pss[k]) > -1e-12)


def test_smoothed_covariances_written_over_the_posterior_ones():
    """rts_backward_into on the packed history with ps = p_post (what the pipeline does, to
    save a fourth array) gives exactly rts_backward's result, and epoch 0's posterior is
    taken as it is (``first``), not from its upper triangle."""
    from sinsnav.nav.linalg import sym_index
    from sinsnav.nav.smoother import rts_backward_into

    rng = np.random.default_rng(4)
    n, steps = 5, 30
    a = rng.normal(size=(steps, n, n))
    p_post = a @ np.transpose(a, (0, 2, 1)) + np.eye(n)
    phi = np.eye(n) + 0.1 * rng.normal(size=(steps, n, n))
    q = np.eye(n) * 0.05
    p_prior = p_post.copy()
    p_prior[1:] = phi[:-1] @ p_post[:-1] @ np.transpose(phi[:-1], (0, 2, 1)) + q
    p_prior = 0.5 * (p_prior + np.transpose(p_prior, (0, 2, 1)))  # as the filter keeps them
    p_post = 0.5 * (p_post + np.transpose(p_post, (0, 2, 1)))
    p_post[0, 0, 1] += 1e-3  # a start covariance off symmetric (products of the alignment)
    dx = rng.normal(size=(steps, n))
    xs, ps = rts_backward(phi, p_prior, p_post, dx)
    iu = np.triu_indices(n)
    pre, buf = p_prior[:, iu[0], iu[1]].copy(), p_post[:, iu[0], iu[1]].copy()
    rows, cols = (a.ravel() for a in np.indices((n, n)))
    phi_c = phi.reshape(steps, n * n).copy()
    xs2, ps2 = rts_backward_into(phi_c, rows, cols, pre, buf, p_post[0].copy(), dx, buf)
    assert ps2 is buf
    np.testing.assert_array_equal(xs2, xs)
    np.testing.assert_array_equal(ps2[:, sym_index(n)], ps)
    assert not np.array_equal(ps, p_post)  # it did smooth
    # the start taken whole: its lower triangle moves the smoothed start
    start = p_post[0].T.copy()
    post = p_post[:, iu[0], iu[1]].copy()
    xs3, _ = rts_backward_into(phi_c, rows, cols, pre, post, start, dx, np.empty_like(pre))
    assert not np.array_equal(xs3[0], xs[0])
