"""Physics tests of roadpipe.physics.vehicle against the paper's Appendix, analytic results and an
independent RK4 integration (Ngwangwa et al. 2010)."""
import copy

import numpy as np
import pytest
import scipy.signal
import yaml

from roadpipe.physics import vehicle as V

G = 9.81


@pytest.fixture(scope="module")
def params():
    return V.load_parameters()


@pytest.fixture(scope="module")
def lpp(params):
    return V.assemble_lpp(params)


@pytest.fixture(scope="module")
def qc(params):
    return V.assemble_quarter_car(params)


def _p(params):
    b, f, r, g, d = (params[k] for k in ("body", "front_axle", "rear_axle", "geometry", "driver"))
    k0, c0 = V.seat_cushion(params)
    return dict(
        Ms=b["sprung_mass_kg"], Is=b["pitch_inertia_kgm2"], muf=f["unsprung_mass_kg"],
        mur=r["unsprung_mass_kg"], ksf=f["suspension_stiffness_npm"],
        csf=f["suspension_damping_nspm"], ktf=f["tyre_stiffness_npm"],
        ctf=f["tyre_damping_nspm"], ksr=r["suspension_stiffness_npm"],
        csr=r["suspension_damping_nspm"], ktr=r["tyre_stiffness_npm"],
        ctr=r["tyre_damping_nspm"], af=g["front_axle_m"], ar=g["rear_axle_m"],
        dr=g["seat_m"], ded=g["engine_m"], m=d["masses_kg"], k0=k0, c0=c0,
        k1=d["stiffness_npm"][1], k2=d["stiffness_npm"][2], k3=d["stiffness_npm"][3],
        c1=d["damping_nspm"][1], c2=d["damping_nspm"][2], c3=d["damping_nspm"][3])


def _appendix_K(s, ks_f, ks_r, kt_f, kt_r, k0, k1, k2, k3):
    """A10 written out element by element (the C matrix has the same pattern, A10 text:
    'the corresponding equations for the damping matrix C ... are similar').

    Typos of the extracted paper fixed here: k_zur4 = k_sr + k_tr (paper: + k_tf);
    c_zuf3 = c_sf + c_tf is the same pattern as k_zuf3 = k_sf + k_tf; A4 uses c_tr (paper c_tf).
    """
    af, ar, dr = s["af"], s["ar"], s["dr"]
    K = np.zeros((8, 8))
    # row/column 1 (zs) and 2 (theta)
    K[0, 0] = ks_f + ks_r + k0                                   # k_zs1
    K[0, 1] = K[1, 0] = -ks_f * af + ks_r * ar - k0 * dr         # k_theta1 = k_zs2
    K[1, 1] = ks_f * af ** 2 + ks_r * ar ** 2 + k0 * dr ** 2     # k_theta2
    K[0, 2] = K[2, 0] = -ks_f                                    # k_zuf1 = k_zs3
    K[0, 3] = K[3, 0] = -ks_r                                    # k_zur1 = k_zs4
    K[0, 4] = K[4, 0] = -k0                                      # k_z0,1 = k_zs5
    K[1, 2] = K[2, 1] = ks_f * af                                # k_zuf2 = k_theta3
    K[1, 3] = K[3, 1] = -ks_r * ar                               # k_zur2 = k_theta4
    K[1, 4] = K[4, 1] = k0 * dr                                  # k_z0,2 = k_theta5
    K[2, 2] = ks_f + kt_f                                        # k_zuf3
    K[3, 3] = ks_r + kt_r                                        # k_zur4 (typo fixed)
    K[4, 4] = k0 + k1 + k3                                       # k_z0,5
    K[4, 5] = K[5, 4] = -k1                                      # k_z1,5 = k_z0,6
    K[4, 7] = K[7, 4] = -k3                                      # k_z3,5 = k_z0,8
    K[5, 5] = k1 + k2                                            # k_z1,6
    K[5, 6] = K[6, 5] = -k2                                      # k_z2,6 = k_z1,7
    K[6, 6] = k2                                                 # k_z2,7
    K[7, 7] = k3                                                 # k_z3,8
    return K


def test_matrices_match_appendix(params, lpp):
    s = _p(params)
    M = np.diag([s["Ms"], s["Is"], s["muf"], s["mur"], *s["m"]])                # A9
    K = _appendix_K(s, s["ksf"], s["ksr"], s["ktf"], s["ktr"], s["k0"], s["k1"], s["k2"],
                    s["k3"])
    C = _appendix_K(s, s["csf"], s["csr"], s["ctf"], s["ctr"], s["c0"], s["c1"], s["c2"],
                    s["c3"])
    np.testing.assert_array_equal(lpp.M, M)
    np.testing.assert_allclose(lpp.K, K, rtol=1e-14, atol=1e-6)
    np.testing.assert_allclose(lpp.C, C, rtol=1e-14, atol=1e-9)
    # A11: F1 = f_ed, F2 = -d_ed f_ed, F3 = ctf zrf' + ktf zrf + f_wf, F4 = ... + f_wr
    F = np.zeros((8, 3))
    F[0, 0], F[1, 0], F[2, 1], F[3, 2] = 1.0, -s["ded"], 1.0, 1.0
    np.testing.assert_array_equal(lpp.F_force, F)
    Kr = np.zeros((8, 2))
    Kr[2, 0], Kr[3, 1] = s["ktf"], s["ktr"]
    np.testing.assert_array_equal(lpp.K_road, Kr)
    Cr = np.zeros((8, 2))
    Cr[2, 0], Cr[3, 1] = s["ctf"], s["ctr"]
    np.testing.assert_array_equal(lpp.C_road, Cr)
    assert lpp.dofs == V.DOFS
    assert lpp.wheelbase_m == pytest.approx(5.5)


def test_matrices_symmetric_definite(lpp, qc):
    for veh in (lpp, qc):
        for A in (veh.M, veh.C, veh.K):
            np.testing.assert_array_equal(A, A.T)
        assert np.all(np.linalg.eigvalsh(veh.K) > 0)
        assert np.all(np.linalg.eigvalsh(veh.C) > -1e-9 * np.abs(veh.C).max())


def test_quarter_car_matrices(params, qc):
    q = params["quarter_car"]
    ks, kt, cs = (q["suspension_stiffness_npm"], q["tyre_stiffness_npm"],
                  q["suspension_damping_nspm"])
    np.testing.assert_array_equal(qc.K, [[ks, -ks], [-ks, ks + kt]])
    np.testing.assert_array_equal(qc.C, [[cs, -cs], [-cs, cs]])
    np.testing.assert_array_equal(qc.M, np.diag([q["sprung_mass_kg"], q["unsprung_mass_kg"]]))
    np.testing.assert_array_equal(qc.K_road, [[0.0], [kt]])


def test_seat_cushion_preload(params):
    # 0.75 x 70 kg x 9.81 = 515.025 N, between the 500 and 600 N rows of Table 1
    k0, c0 = V.seat_cushion(params)
    w = (515.025 - 500) / 100
    assert k0 == pytest.approx(50210 + w * (59300 - 50210), rel=1e-12)
    assert c0 == pytest.approx(276 + w * (280 - 276), rel=1e-12)


def test_state_space_is_eq6(lpp):
    ss = V.state_space(lpp)
    Minv = np.linalg.inv(lpp.M)
    n = 8
    np.testing.assert_allclose(ss.A[:n, n:], np.eye(n))
    np.testing.assert_allclose(ss.A[n:, :n], -Minv @ lpp.K, rtol=1e-12)
    np.testing.assert_allclose(ss.A[n:, n:], -Minv @ lpp.C, rtol=1e-12)
    np.testing.assert_allclose(ss.B[n:, 2:], Minv @ lpp.F_force, rtol=1e-12)


# ---- modes ----------------------------------------------------------------------------

def _qc_analytic_hz(params):
    """Undamped 2-DOF QC: ms mu w^4 - (ms (ks + kt) + mu ks) w^2 + ks kt = 0."""
    q = params["quarter_car"]
    ms, mu = q["sprung_mass_kg"], q["unsprung_mass_kg"]
    ks, kt = q["suspension_stiffness_npm"], q["tyre_stiffness_npm"]
    w2 = np.roots([ms * mu, -(ms * (ks + kt) + mu * ks), ks * kt])
    return np.sort(np.sqrt(w2.real)) / (2 * np.pi)


def test_quarter_car_modes_analytic_and_paper(params, qc):
    md = V.modes(qc)
    analytic = _qc_analytic_hz(params)
    np.testing.assert_allclose(md["undamped"]["frequency_hz"], analytic, rtol=1e-10)
    assert md["label"] == ["bounce", "axle hop"]
    # Paper Sec. 4: bounce 0.95 Hz, axle hop 4.1 Hz, read off step responses (Fig. 5): a
    # plot-reading tolerance of 5 % covers it. The QC reproduces both.
    bounce, hop = md["natural_hz"]
    assert bounce == pytest.approx(0.95, rel=0.05)
    assert hop == pytest.approx(4.1, rel=0.05)
    # light damping: damped and undamped within 1 %
    np.testing.assert_allclose(md["damped_hz"], analytic, rtol=0.01)


def test_lpp_modes(params, lpp):
    md = V.modes(lpp)
    byl = dict(zip(md["label"], md["natural_hz"]))
    for lab in ("bounce", "pitch", "front axle hop", "rear axle hop"):
        assert lab in byl, md["label"]
    # independent reference: the 4-DOF truck without seat/driver (52.5 kg on 82 t) from the
    # hand-written A10 matrices; the driver shifts the vehicle modes by < 1 %
    s = _p(params)
    K4 = _appendix_K(s, s["ksf"], s["ksr"], s["ktf"], s["ktr"], 0, 0, 0, 0)[:4, :4]
    M4 = np.diag([s["Ms"], s["Is"], s["muf"], s["mur"]])
    f4 = np.sqrt(np.sort(np.linalg.eigvals(np.linalg.solve(M4, K4)).real)) / (2 * np.pi)
    got = [byl["bounce"], byl["pitch"], byl["front axle hop"], byl["rear axle hop"]]
    np.testing.assert_allclose(got, f4, rtol=0.01)
    # paper: pitch 1.4 Hz (5 % plot-reading tolerance) -- reproduced by the LPP
    assert byl["pitch"] == pytest.approx(1.4, rel=0.05)
    # paper: bounce 0.95 Hz and hop 4.1 Hz are the QC's; the LPP's own bounce is 1.07 Hz and
    # its front axle hop 4.25 Hz (rear 5.06 Hz): the same parameters do not give 0.95 Hz.
    assert byl["bounce"] == pytest.approx(1.07, abs=0.01)
    assert byl["front axle hop"] == pytest.approx(4.1, rel=0.05)
    # oscillatory driver/seat modes reach about 24 Hz (DESIGN.md); one driver pair is
    # overdamped (two real eigenvalues, damping ratio 1)
    osc = md["damping_ratio"] < 1 - 1e-9
    assert max(md["natural_hz"][osc]) == pytest.approx(24.0, rel=0.05)
    assert sum(lab.startswith("overdamped") for lab in md["label"]) == 2


def test_payload_lowers_bounce(params):
    f = []
    for frac in (0.0, 0.25, 0.5):
        veh = V.assemble_lpp(params, payload_fraction=frac)
        md = V.modes(veh)
        f.append(dict(zip(md["label"], md["natural_hz"]))["bounce"])
    assert f[0] > f[1] > f[2]
    gvm = V.gross_vehicle_mass(params)
    assert gvm == pytest.approx(65790 + 2 * 8578 + 52.5)
    ms = params["body"]["sprung_mass_kg"]
    expect = np.sqrt(ms / (ms + 0.5 * gvm))      # mass on fixed springs: f ~ 1/sqrt(m)
    assert f[2] / f[0] == pytest.approx(expect, rel=0.05)
    veh = V.assemble_lpp(params, payload_fraction=0.5)
    assert veh.M[1, 1] / veh.M[0, 0] == pytest.approx(
        params["body"]["pitch_inertia_kgm2"] / ms)   # constant radius of gyration
    with pytest.raises(ValueError, match="payload_fraction"):
        V.assemble_lpp(params, payload_fraction=-0.1)


# ---- static deflection ----------------------------------------------------------------

def test_static_deflection_quarter_car(params, qc):
    q = params["quarter_car"]
    ms, mu = q["sprung_mass_kg"], q["unsprung_mass_kg"]
    z = V.static_deflection(qc, G)
    assert -z[0] == pytest.approx(ms * G / q["suspension_stiffness_npm"]
                                  + (ms + mu) * G / q["tyre_stiffness_npm"], rel=1e-12)
    assert -z[1] == pytest.approx((ms + mu) * G / q["tyre_stiffness_npm"], rel=1e-12)


def test_static_deflection_lpp_lever_rule(params, lpp):
    s = _p(params)
    L = s["af"] + s["ar"]
    md = sum(s["m"])                               # seated driver on the seat point
    Wb, Wd = s["Ms"] * G, md * G
    Fsf = (Wb * s["ar"] + Wd * (s["ar"] + s["dr"])) / L    # moments about the rear axle
    Fsr = (Wb * s["af"] + Wd * (s["af"] - s["dr"])) / L
    zuf = -(Fsf + s["muf"] * G) / s["ktf"]
    zur = -(Fsr + s["mur"] * G) / s["ktr"]
    zsf = zuf - Fsf / s["ksf"]
    zsr = zur - Fsr / s["ksr"]
    theta = (zsr - zsf) / L                        # Eqs. 2-3
    zs = zsf + s["af"] * theta
    zsd = zs - s["dr"] * theta                     # Eq. 5
    m0, m1, m2, m3 = s["m"]
    z0 = zsd - Wd / s["k0"]
    z1 = z0 - (m1 + m2) * G / s["k1"]
    z2 = z1 - m2 * G / s["k2"]
    z3 = z0 - m3 * G / s["k3"]
    np.testing.assert_allclose(V.static_deflection(lpp, G),
                               [zs, theta, zuf, zur, z0, z1, z2, z3], rtol=1e-10)


# ---- step response (Fig. 5) -----------------------------------------------------------

def test_step_response(lpp):
    step, speed = 0.1, 20.0
    r = V.step_response(lpp, step_m=step, speed_kmh=speed, duration_s=60.0, rate_hz=1000.0)
    t = r["time_s"]
    delay = lpp.wheelbase_m / (speed / 3.6)
    assert r["attrs"]["rear_delay_s"] == pytest.approx(delay, abs=1e-3)

    def first(sig, level):
        return t[np.argmax(np.abs(sig) > level)]

    # the front axle responds at once, the rear axle one wheelbase / speed later
    assert first(r["disp_front_axle_m"], 0.2 * step) < 0.05
    assert first(r["disp_rear_axle_m"], 0.2 * step) == pytest.approx(delay, abs=0.05)
    assert np.max(np.abs(r["disp_rear_axle_m"][t < delay - 0.01])) < 0.2 * step
    # steady state: everything lifted by the step, no pitch, no suspension deflection
    for d in V.DOFS:
        target = 0.0 if d == "theta" else step
        assert r[V.disp_key(d)][-1] == pytest.approx(target, abs=1e-3 * step), d
    # after the transient the sprung mass rings at the bounce mode
    md = V.modes(lpp)
    f_bounce = dict(zip(md["label"], md["damped_hz"]))["bounce"]
    sel = t > delay + 2.0
    z = r["disp_sprung_m"][sel] - step
    zc = np.flatnonzero(np.diff(np.sign(z)) != 0)
    f_zc = (zc.size - 1) / (2 * (zc[-1] - zc[0]) * (t[1] - t[0]))
    assert f_zc == pytest.approx(f_bounce, rel=0.01)


def test_step_response_quarter_car(qc):
    r = V.step_response(qc, step_m=1.0, speed_kmh=20.0, duration_s=60.0)
    assert r["disp_sprung_m"][-1] == pytest.approx(1.0, abs=1e-3)
    assert r["disp_unsprung_m"][-1] == pytest.approx(1.0, abs=1e-3)
    t = r["time_s"]
    sel = t > 2.0
    z = r["disp_sprung_m"][sel] - 1.0
    zc = np.flatnonzero(np.diff(np.sign(z)) != 0)
    f_zc = (zc.size - 1) / (2 * (zc[-1] - zc[0]) * (t[1] - t[0]))
    assert f_zc == pytest.approx(V.modes(qc)["damped_hz"][0], rel=0.01)


# ---- the one discretisation (simulator and Kalman smoother) --------------------------

def test_discretise_matches_integration_of_a_linear_input(lpp):
    # an independent reference: scipy's adaptive integrator on x' = A x + B u + B_rate u'
    # with u linear over the step, from a nonzero state; damped-tyre-like rate terms included
    from scipy.integrate import solve_ivp

    ss = V.state_space(lpp)
    A, B = ss.A, ss.B[:, :2]
    rng = np.random.default_rng(0)
    B_rate = 0.1 * rng.standard_normal(B.shape)
    h = 0.0125
    x0, u0, u1 = rng.standard_normal(A.shape[0]), np.array([0.01, -0.02]), np.array([0.03, 0.0])
    du = (u1 - u0) / h

    def reference(rate):
        f = lambda t, x: A @ x + B @ (u0 + du * t) + (rate @ du if rate is not None else 0.0)
        return solve_ivp(f, (0.0, h), x0, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]

    for rate in (None, B_rate):
        Phi, B0, B1 = V.discretise(A, B, h, "foh", B_rate=rate)
        np.testing.assert_allclose(Phi @ x0 + B0 @ u0 + B1 @ u1, reference(rate),
                                   rtol=1e-8, atol=1e-10)
    Phi, B0, B1 = V.discretise(A, B, h, "zoh")
    assert not np.any(B1)
    f = lambda t, x: A @ x + B @ u0
    ref = solve_ivp(f, (0.0, h), x0, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    np.testing.assert_allclose(Phi @ x0 + B0 @ u0, ref, rtol=1e-8, atol=1e-10)
    # negative control: the zero-order hold is not the first-order one for a moving input
    Pf, B0f, B1f = V.discretise(A, B, h, "foh")
    assert not np.allclose(B0 @ u0, B0f @ u0 + B1f @ u1, rtol=1e-3)
    with pytest.raises(ValueError, match="first-order hold"):
        V.discretise(A, B, h, "zoh", B_rate=B_rate)
    with pytest.raises(ValueError, match="hold"):
        V.discretise(A, B, h, "linear")


# ---- simulation against an RK4 reference ----------------------------------------------

def _rk4_reference(vehicle, x, zr, speed_kmh, fs):
    """Hand-written RK4 on the same A, B at rate fs, road linearly interpolated in time,
    rear wheel delayed by the wheelbase; returns accelerations at the road samples."""
    ss = V.state_space(vehicle)
    v = speed_kmh / 3.6
    h = 1.0 / fs
    n_steps = int(round((x[-1] - x[0]) / v / h))
    every = int(round((x[1] - x[0]) / v / h))
    nr = len(vehicle.road_inputs)
    nu = ss.B.shape[1]

    def u(t):
        out = np.zeros(nu)
        for j, off in enumerate(vehicle.road_offsets_m):
            out[j] = np.interp(x[0] + v * t - off, x, zr) - zr[0]
        return out

    A, B = ss.A, ss.B
    f = lambda t, s: A @ s + B @ u(t)  # noqa: E731
    s = np.zeros(A.shape[0])
    acc = [ss.C[8:] @ s + ss.D[8:] @ u(0.0)]
    for k in range(n_steps):
        t = k * h
        k1 = f(t, s)
        k2 = f(t + h / 2, s + h / 2 * k1)
        k3 = f(t + h / 2, s + h / 2 * k2)
        k4 = f(t + h, s + h * k3)
        s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if (k + 1) % every == 0:
            acc.append(ss.C[8:] @ s + ss.D[8:] @ u(t + h))
    assert nr == 2
    return np.array(acc).T


def _accels(res):
    return np.array([res[V.accel_key(d)] for d in V.DOFS])


def test_simulate_matches_rk4_foh_exact(lpp):
    rng = np.random.default_rng(3)
    x = np.arange(41) * 0.25                       # 10 m, wheelbase = 22 samples: on the grid
    zr = np.cumsum(rng.standard_normal(x.size)) * 2e-3
    ref = _rk4_reference(lpp, x, zr, 20.0, fs=20000.0)     # 900 x 22.2 Hz
    res = V.simulate(x, zr, 20.0, lpp, internal_rate_hz=1000, antialias=False)
    err = np.abs(_accels(res) - ref).max(axis=1)
    rms = np.sqrt(np.mean(ref ** 2, axis=1))
    assert np.all(err < 1e-6 * rms), err / rms
    # ZOH converges to the same answer, first order in the step
    e = []
    for rate in (1000, 4000):
        r = V.simulate(x, zr, 20.0, lpp, internal_rate_hz=rate, antialias=False, hold="zoh")
        e.append(np.abs(_accels(r) - ref).max(axis=1)[0] / rms[0])
    assert e[1] < e[0] / 2.5
    assert e[1] > 1e-6


def test_simulate_rear_offgrid_converges(lpp):
    rng = np.random.default_rng(4)
    dx = 0.27                                      # wheelbase / dx = 20.37: rear knots off grid
    x = np.arange(41) * dx
    zr = np.cumsum(rng.standard_normal(x.size)) * 2e-3
    v = 20.0 / 3.6
    fs_ref = 1000 * v / dx                          # integer multiple of the output rate
    ref = _rk4_reference(lpp, x, zr, 20.0, fs=fs_ref)
    rms = np.sqrt(np.mean(ref ** 2, axis=1))
    errs = []
    for rate in (1000, 4000):
        r = V.simulate(x, zr, 20.0, lpp, internal_rate_hz=rate, antialias=False)
        shift = lpp.wheelbase_m * r["attrs"]["decimation"] / dx
        assert abs(shift - round(shift)) > 0.01    # really off the internal grid
        errs.append(np.max(np.abs(_accels(r) - ref).max(axis=1) / rms))
    assert errs[0] < 0.02
    assert errs[1] < errs[0] / 2


def test_simulate_outputs_and_start_equilibrium(lpp):
    x = np.arange(400) * 0.25
    zr = np.full(x.size, 0.05)                      # flat road at 5 cm: nothing moves
    r = V.simulate(x, zr, 30.0, lpp)
    for d in V.DOFS:
        assert np.allclose(r[V.accel_key(d)], 0.0, atol=1e-12)
        assert np.allclose(r[V.disp_key(d)], 0.0 if d == "theta" else 0.05, atol=1e-12)
    assert r["attrs"]["output_rate_hz"] == pytest.approx(30 / 3.6 / 0.25)
    assert r["attrs"]["internal_rate_hz"] >= 1000
    assert r["attrs"]["internal_rate_hz"] / r["attrs"]["output_rate_hz"] == r["attrs"][
        "decimation"]
    np.testing.assert_allclose(r["time_s"], x / (30 / 3.6))
    for key in ("accel_sprung_mps2", "accel_front_axle_mps2", "accel_torso_mps2",
                "road_front_m", "road_rear_m", "force_engine_n"):
        assert r[key].shape == x.shape


def test_rear_road_is_delayed_front(lpp):
    x = np.arange(200) * 0.25
    zr = np.sin(2 * np.pi * x / 7.0) * 0.01
    r = V.simulate(x, zr, 50.0, lpp)
    q = int(round(lpp.wheelbase_m / 0.25))
    np.testing.assert_allclose(r["road_front_m"], zr)
    np.testing.assert_allclose(r["road_rear_m"][q:], zr[:-q], atol=1e-15)
    np.testing.assert_allclose(r["road_rear_m"][:q], zr[0])


# ---- anti-aliasing --------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["causal", "zero_phase"])
def test_antialias_removes_above_nyquist_forcing(lpp, mode):
    """Flat road, engine force band-limited to 18-40 Hz (4th-order band-pass), above the
    11.1 Hz output Nyquist at 20 km/h / 0.25 m: plain sampling folds it into the band, the
    logger's filter (-40 dB and more above 16 Hz; zero-phase: squared, -80 dB) does not."""
    x = np.arange(2049) * 0.25
    zr = np.zeros(x.size)
    lev = {"tyre_harmonic_fractions": (0.0,), "tyre_noise_fraction": 0.0,
           "engine_band_hz": (18.0, 40.0)}
    kw = dict(extraneous_forces=True, force_levels=lev, seed=1)
    on = V.simulate(x, zr, 20.0, lpp, antialias=mode, **kw)
    off = V.simulate(x, zr, 20.0, lpp, antialias=False, **kw)
    for key in ("accel_sprung_mps2", "accel_torso_mps2", "accel_front_axle_mps2"):
        p_on, p_off = np.mean(on[key] ** 2), np.mean(off[key] ** 2)
        assert p_off > 0
        assert p_on < 0.01 * p_off, key


@pytest.mark.parametrize("mode", ["causal", "zero_phase"])
def test_antialias_preserves_band_of_road_response(lpp, mode):
    """In the band below 0.3 x output rate the filtered, sampled spectrum matches an
    alias-free reference (same piecewise-linear road sampled 10x finer); unfiltered sampling
    adds folded axle-hop/tyre energy."""
    rng = np.random.default_rng(1)
    dx, n = 0.25, 801
    x = np.arange(n) * dx
    zr = rng.standard_normal(n) * 2e-3
    xf = np.arange((n - 1) * 10 + 1) * dx / 10
    ref = V.simulate(xf, np.interp(xf, x, zr), 20.0, lpp, antialias=False)
    on = V.simulate(x, zr, 20.0, lpp, antialias=mode)
    off = V.simulate(x, zr, 20.0, lpp, antialias=False)
    fs = on["attrs"]["output_rate_hz"]
    key = "accel_front_axle_mps2"
    f_ref, p_ref = scipy.signal.welch(ref[key], fs=10 * fs, nperseg=2560)
    f, p_on = scipy.signal.welch(on[key], fs=fs, nperseg=256)
    _, p_off = scipy.signal.welch(off[key], fs=fs, nperseg=256)
    band = (f > 0) & (f < 0.3 * fs)
    p_ref = np.interp(f, f_ref, p_ref)
    e_on = abs(p_on[band].sum() / p_ref[band].sum() - 1)
    e_off = abs(p_off[band].sum() / p_ref[band].sum() - 1)
    assert e_on < 0.02
    assert e_off > 3 * e_on


def test_zero_phase_antialias_has_no_delay(lpp):
    x = np.arange(1025) * 0.25
    zr = np.sin(2 * np.pi * x / 20.0) * 0.01        # 0.28 Hz at 20 km/h
    causal = V.simulate(x, zr, 20.0, lpp, antialias="causal")
    zp = V.simulate(x, zr, 20.0, lpp, antialias="zero_phase")
    raw = V.simulate(x, zr, 20.0, lpp, antialias=False)
    mid = slice(300, 700)
    k = "disp_sprung_m"
    assert np.max(np.abs(zp[k][mid] - raw[k][mid])) < 1e-3 * np.ptp(raw[k])
    lag = np.argmax(np.correlate(causal[k][mid] - causal[k][mid].mean(),
                                 raw[k][mid] - raw[k][mid].mean(), "full")) - 399
    gd = causal["attrs"]["antialias_group_delay_s"] * causal["attrs"]["output_rate_hz"]
    assert lag == round(gd)


def _lag(a, b):
    """Lag [samples] of `a` behind `b` at the cross-correlation peak."""
    a, b = a - a.mean(), b - b.mean()
    return int(np.argmax(np.correlate(a, b, "full"))) - (b.size - 1)


def test_default_antialias_is_zero_phase_without_delay(lpp):
    """Default = ideal, delay-free sampling: no lag against the unfiltered response (and so
    against the road), while the logger's causal filter lags by its group delay 5.13 / (2 pi
    fc) = 0.092 s = 2.04 samples at 20 km/h / 0.25 m. Booleans: True -> zero_phase,
    False -> none."""
    rng = np.random.default_rng(11)
    x = np.arange(1025) * 0.25
    # broadband road (random walk) so the correlation peak is sharp
    zr = np.cumsum(rng.standard_normal(x.size)) * 1e-3
    raw = V.simulate(x, zr, 20.0, lpp, antialias="none")
    default = V.simulate(x, zr, 20.0, lpp)
    causal = V.simulate(x, zr, 20.0, lpp, antialias="causal")
    assert default["attrs"]["antialias"] == "zero_phase"
    assert default["attrs"]["antialias_group_delay_s"] == 0.0
    gd = causal["attrs"]["antialias_group_delay_s"]
    fc = causal["attrs"]["antialias_cutoff_hz"]
    assert gd == pytest.approx(5.1258 / (2 * np.pi * fc), rel=1e-4)
    assert gd * causal["attrs"]["output_rate_hz"] == pytest.approx(2.04, abs=0.01)
    mid = slice(100, 925)
    for key in ("accel_sprung_mps2", "accel_front_axle_mps2", "disp_sprung_m"):
        assert _lag(default[key][mid], raw[key][mid]) == 0, key
        assert _lag(causal[key][mid], raw[key][mid]) == 2, key
    for flag, mode in ((True, "zero_phase"), (False, "none")):
        r = V.simulate(x, zr, 20.0, lpp, antialias=flag)
        assert r["attrs"]["antialias"] == mode
        ref = default if mode == "zero_phase" else raw
        np.testing.assert_array_equal(r["accel_sprung_mps2"], ref["accel_sprung_mps2"])
    with pytest.raises(ValueError, match="antialias"):
        V.simulate(x, zr, 20.0, lpp, antialias="butterworth")


# ---- varying speed, logged in time ----------------------------------------------------

@pytest.mark.parametrize("mode,forces", [("zero_phase", False), ("causal", False),
                                         ("none", False), ("zero_phase", True)])
def test_simulate_drive_constant_speed_equals_simulate(lpp, mode, forces):
    """18 km/h = 5 m/s over dx = 0.25 m is 20 Hz: logging at 20 Hz puts the log instants on
    the road stations and both runs use m = 100 internal steps (2 kHz), the same filter and
    the same recursion. The inputs then differ only by rounding in x(t) (cumulative sum of
    dx / v; measured |dx| <= 1.1e-12 m), which the stable recursion passes on as relative
    differences ~1e-11 (measured 1.1-1.6e-11 of each channel's rms, forces on or off); 1e-9
    leaves a 60x margin."""
    rng = np.random.default_rng(8)
    x = np.arange(513) * 0.25
    zr = np.cumsum(rng.standard_normal(x.size)) * 1e-3
    kw = dict(antialias=mode, extraneous_forces=forces, seed=3)   # same draws, same order
    a = V.simulate(x, zr, 18.0, lpp, **kw)
    b = V.simulate_drive(x, zr, lpp, 18.0, log_rate_hz=20.0, **kw)
    assert b["attrs"]["decimation"] == a["attrs"]["decimation"] == 100
    assert b["attrs"]["internal_rate_hz"] == pytest.approx(a["attrs"]["internal_rate_hz"])
    assert b["attrs"]["antialias_group_delay_s"] == pytest.approx(
        a["attrs"]["antialias_group_delay_s"])
    np.testing.assert_allclose(b["time_s"], a["time_s"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b["distance_m"], a["distance_m"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b["speed_kmh"], 18.0, rtol=1e-12)
    keys = [k for k in a if k != "attrs"]
    assert set(b) - set(a) == {"speed_kmh"} and set(keys) <= set(b)
    for k in keys:
        rms = np.sqrt(np.mean(a[k] ** 2))
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9 * rms + 1e-300, err_msg=k)


def test_simulate_drive_position_and_speed_exact(lpp):
    """Speed linear in distance, v = v0 + a x: then exactly x(t) = v0 (e^(a t) - 1) / a and
    v(t) = v0 e^(a t) (the map is closed form per interval, not a quadrature)."""
    x = np.arange(801) * 0.25                                  # 200 m
    v0, v1 = 20.0 / 3.6, 60.0 / 3.6
    a = (v1 - v0) / x[-1]
    r = V.simulate_drive(x, np.zeros(x.size), lpp, (v0 + a * x) * 3.6, log_rate_hz=100.0)
    t = r["time_s"]
    np.testing.assert_allclose(t, np.arange(t.size) / 100.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["distance_m"], v0 * np.expm1(a * t) / a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["speed_kmh"], v0 * np.exp(a * t) * 3.6, rtol=1e-12)
    # the log stops at the last instant before the front axle reaches the last station
    t_end = np.log(v1 / v0) / a
    assert t[-1] <= t_end < t[-1] + 0.01
    assert r["attrs"]["duration_s"] == pytest.approx(t[-1])
    for d in V.DOFS:                                           # flat road: nothing moves
        assert np.all(r[V.accel_key(d)] == 0.0)


def test_simulate_drive_rear_axle_meets_bump_one_wheelbase_on(lpp):
    """Triangular bump (0.2 m wide, 5 mm) at 40 m, speed ramping 15 -> 65 km/h: the rear
    wheel's road and the rear-axle acceleration peak when the front axle is one wheelbase
    past the bump, to within one log interval of travel (0.047 m); the time between the
    front and rear hits is int dx / v over the wheelbase (0.6037 s), not wheelbase / v at
    the bump (0.6253 s, 4 log samples more)."""
    x = np.arange(2401) * 0.05                                 # 120 m
    xb, hw, L = 40.0, 0.1, lpp.wheelbase_m
    zr = np.clip(1 - np.abs(x - xb) / hw, 0, None) * 0.005
    kmh = 15.0 + 50.0 * x / x[-1]
    r = V.simulate_drive(x, zr, lpp, kmh)                       # defaults: 200 Hz, zero phase
    d, t, fs = r["distance_m"], r["time_s"], r["attrs"]["log_rate_hz"]
    step = np.max(np.diff(d))                                   # travel per log interval
    i_f, i_r = np.argmax(r["road_front_m"]), np.argmax(r["road_rear_m"])
    assert abs(d[i_f] - xb) <= step / 2 + 1e-9
    assert abs(d[i_r] - (xb + L)) <= step / 2 + 1e-9
    assert r["road_rear_m"][i_r] == pytest.approx(0.005, rel=0.5)
    ra = np.abs(r["accel_rear_axle_mps2"])
    assert abs(d[np.argmax(ra)] - (xb + L)) <= step
    # the front hit reaches the rear axle only through the body: < 2 % of the direct hit
    assert ra[d < xb + L - 0.5].max() < 0.02 * ra.max()
    xs = np.linspace(xb, xb + L, 20001)
    dt_exact = np.trapezoid(3.6 / np.interp(xs, x, kmh), xs)
    assert abs((t[i_r] - t[i_f]) - dt_exact) <= 1.0 / fs + 1e-9
    assert abs((t[i_r] - t[i_f]) - L / (np.interp(xb, x, kmh) / 3.6)) > 3.0 / fs
    np.testing.assert_allclose(r["speed_kmh"], 15.0 + 50.0 * d / x[-1], rtol=1e-9)


def test_simulate_drive_bad_speed(lpp):
    x = np.arange(100) * 0.25
    zr = np.zeros(x.size)
    sp = np.full(x.size, 30.0)
    for i, bad in ((3, 0.0), (17, -5.0), (42, np.nan), (99, np.inf)):
        s = sp.copy()
        s[i] = bad
        with pytest.raises(ValueError, match=rf"speed_kmh.*index {i}\b"):
            V.simulate_drive(x, zr, lpp, s)
    for bad in (0.0, -30.0, np.nan):
        with pytest.raises(ValueError, match="speed_kmh"):
            V.simulate_drive(x, zr, lpp, bad)
    for s in (sp[:-1], np.full((2, x.size), 30.0)):
        with pytest.raises(ValueError, match=r"speed_kmh.*one value per station"):
            V.simulate_drive(x, zr, lpp, s)
    with pytest.raises(ValueError, match="speed_kmh"):
        V.simulate_drive(x, zr, lpp, "fast")
    with pytest.raises(ValueError, match="log_rate_hz"):
        V.simulate_drive(x, zr, lpp, 30.0, log_rate_hz=0.0)
    with pytest.raises(ValueError, match="monotonic"):
        V.simulate_drive(x[::-1], zr, lpp, 30.0)


def test_simulate_drive_deterministic(lpp):
    rng = np.random.default_rng(2)
    x = np.arange(401) * 0.25
    zr = np.cumsum(rng.standard_normal(x.size)) * 1e-3
    kmh = 40.0 + 20.0 * np.sin(2 * np.pi * x / 60.0)
    a = V.simulate_drive(x, zr, lpp, kmh)
    b = V.simulate_drive(x, zr, lpp, kmh)
    for k in a:
        if k != "attrs":
            np.testing.assert_array_equal(a[k], b[k])
    f1 = V.simulate_drive(x, zr, lpp, kmh, extraneous_forces=True, seed=1)
    f1b = V.simulate_drive(x, zr, lpp, kmh, extraneous_forces=True, seed=1)
    f2 = V.simulate_drive(x, zr, lpp, kmh, extraneous_forces=True, seed=2)
    np.testing.assert_array_equal(f1["accel_torso_mps2"], f1b["accel_torso_mps2"])
    assert not np.allclose(f1["accel_torso_mps2"], f2["accel_torso_mps2"])
    assert np.all(a["force_engine_n"] == 0) and np.any(f1["force_engine_n"] != 0)
    assert a["attrs"]["antialias"] == "zero_phase" and a["attrs"]["log_rate_hz"] == 200.0


# ---- extraneous forces ----------------------------------------------------------------

def test_extraneous_forces_switch_and_seed(lpp):
    rng = np.random.default_rng(0)
    x = np.arange(513) * 0.25
    zr = np.cumsum(rng.standard_normal(x.size)) * 1e-3
    a = V.simulate(x, zr, 20.0, lpp)
    b = V.simulate(x, zr, 20.0, lpp, seed=5)
    for key in ("force_engine_n", "force_tyre_front_n", "force_tyre_rear_n"):
        assert np.all(a[key] == 0)
    np.testing.assert_array_equal(a["accel_sprung_mps2"], b["accel_sprung_mps2"])
    f1 = V.simulate(x, zr, 20.0, lpp, extraneous_forces=True, seed=1)
    f1b = V.simulate(x, zr, 20.0, lpp, extraneous_forces=True, seed=1)
    f2 = V.simulate(x, zr, 20.0, lpp, extraneous_forces=True, seed=2)
    np.testing.assert_array_equal(f1["accel_torso_mps2"], f1b["accel_torso_mps2"])
    assert not np.allclose(f1["accel_torso_mps2"], f2["accel_torso_mps2"])
    assert not np.allclose(f1["accel_torso_mps2"], a["accel_torso_mps2"])
    # documented level: engine force rms = 0.5 % of the sprung weight
    rms = np.sqrt(np.mean(f1["force_engine_n"] ** 2))
    assert rms == pytest.approx(0.005 * lpp.M[0, 0] * G, rel=0.1)
    with pytest.raises(ValueError, match="force_levels"):
        V.simulate(x, zr, 20.0, lpp, extraneous_forces=True, force_levels={"bogus": 1})


# ---- bad input ------------------------------------------------------------------------

def test_bad_input(lpp):
    x = np.arange(100) * 0.25
    zr = np.zeros(x.size)
    for bad in (-20.0, 0.0, np.nan):
        with pytest.raises(ValueError, match="speed_kmh"):
            V.simulate(x, zr, bad, lpp)
    z2 = zr.copy()
    z2[10] = np.nan
    with pytest.raises(ValueError, match="elevation_m"):
        V.simulate(x, z2, 20.0, lpp)
    x2 = x.copy()
    x2[[10, 11]] = x2[[11, 10]]
    with pytest.raises(ValueError, match="monotonic"):
        V.simulate(x2, zr, 20.0, lpp)
    with pytest.raises(ValueError, match="uniformly"):
        V.simulate(x ** 1.1, zr, 20.0, lpp)
    with pytest.raises(ValueError, match="internal_rate_hz"):
        V.simulate(x, zr, 20.0, lpp, internal_rate_hz=500)
    with pytest.raises(ValueError, match="equal length"):
        V.simulate(x, zr[:-1], 20.0, lpp)


def test_load_parameters_by_packaged_name_or_path(params, tmp_path):
    assert V.load_parameters("haul_truck") == params
    path = tmp_path / "truck.yaml"
    path.write_text(yaml.safe_dump(params))
    assert V.load_parameters(path) == params
    assert V.load_parameters(str(path)) == params


def test_load_parameters_names_what_is_wrong(params, tmp_path):
    with pytest.raises(ValueError, match="'no_such_truck'.*packaged: city_bus, haul_truck, passenger_car"):
        V.load_parameters("no_such_truck")
    with pytest.raises(ValueError, match="no such parameter file"):
        V.load_parameters(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="no such parameter file"):
        V.load_parameters("missing.yaml")                 # a .yaml name is a path
    bad = copy.deepcopy(params)
    bad["body"]["sprung_mass_kg"] = -1.0
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ValueError, match=r"bad\.yaml.*body\.sprung_mass_kg"):
        V.load_parameters(path)
    path.write_text("body: [unclosed\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        V.load_parameters(path)


def test_validate_parameters(params):
    p = copy.deepcopy(params)
    del p["front_axle"]["tyre_stiffness_npm"]
    with pytest.raises(ValueError, match="front_axle.tyre_stiffness_npm"):
        V.validate_parameters(p)
    p = copy.deepcopy(params)
    p["rear_axle"]["suspension_damping_nspm"] = -1.0
    with pytest.raises(ValueError, match="rear_axle.suspension_damping_nspm"):
        V.validate_parameters(p)
    p = copy.deepcopy(params)
    p["body"]["sprung_mass_kg"] = 0.0
    with pytest.raises(ValueError, match="body.sprung_mass_kg"):
        V.validate_parameters(p)
    p = copy.deepcopy(params)
    p["driver"]["stiffness_npm"][2] = -5.0
    with pytest.raises(ValueError, match=r"driver.stiffness_npm\[2\]"):
        V.validate_parameters(p)
    assert V.validate_parameters(copy.deepcopy(params))


# --------------------------------------------------------------------------------------
# the second packaged vehicle: a passenger car (Abid, Chen and Nassar 2015, Table 2)
# --------------------------------------------------------------------------------------

def _mode_hz(vehicle):
    """Label -> natural frequency [Hz] of :func:`V.modes`."""
    m = V.modes(vehicle)
    return dict(zip(m["label"], m["natural_hz"]))


@pytest.fixture(scope="module")
def car_params():
    return V.load_parameters("passenger_car")


@pytest.fixture(scope="module")
def car(car_params):
    return V.assemble_lpp(car_params)


def test_passenger_car_is_packaged_and_valid(car_params):
    assert "passenger_car" in V.packaged_vehicles()
    assert V.validate_parameters(copy.deepcopy(car_params))
    # the source's per-corner values, doubled to the axle (header of passenger_car.yaml)
    assert car_params["body"]["sprung_mass_kg"] == 1460.0
    assert car_params["body"]["pitch_inertia_kgm2"] == 2460.0
    assert car_params["front_axle"]["suspension_stiffness_npm"] == 2 * 19960.0
    assert car_params["rear_axle"]["suspension_damping_nspm"] == 2 * 1690.0
    assert car_params["front_axle"]["tyre_stiffness_npm"] == 2 * 175500.0
    assert car_params["rear_axle"]["unsprung_mass_kg"] == 2 * 35.5
    g = car_params["geometry"]
    assert g["front_axle_m"] + g["rear_axle_m"] == pytest.approx(2.814)
    assert -g["rear_axle_m"] < g["seat_m"] < g["front_axle_m"]     # the driver sits in the car
    # the driver's pre-load (515 N) is inside the seat table: the truck's k0, c0
    k0, c0 = V.seat_cushion(car_params)
    assert (k0, c0) == pytest.approx(V.seat_cushion(V.load_parameters()))


def test_passenger_car_modes_in_car_bands(car_params, car):
    m = V.modes(car)
    f = dict(zip(m["label"], m["natural_hz"]))
    # measured: bounce 0.996 Hz, pitch 1.29 Hz, axle hop 11.04 / 11.43 Hz
    assert 0.9 < f["bounce"] < 1.5
    assert 1.0 < f["pitch"] < 2.0
    assert f["bounce"] < f["pitch"]
    assert 10.0 < f["front axle hop"] < 15.0
    assert 10.0 < f["rear axle hop"] < 15.0
    # body modes damped like a car's (0.2-0.4), not like the truck's (a few %)
    z = dict(zip(m["label"], m["damping_ratio"]))
    assert 0.1 < z["bounce"] < 0.5 and 0.1 < z["pitch"] < 0.5
    fq = _mode_hz(V.assemble_quarter_car(car_params))
    assert 1.0 < fq["bounce"] < 1.5 and 10.0 < fq["axle hop"] < 15.0   # 1.13, 11.0 Hz
    # far from the truck's 4-5 Hz hop: the sampling of a car's hop needs a faster log
    truck = _mode_hz(V.assemble_lpp())
    assert f["front axle hop"] > 2 * truck["rear axle hop"]


def test_passenger_car_simulates_class_c_at_50_kmh(car):
    from roadpipe.physics import road

    dx = 0.25
    x, zr = road.synthesize_profile(256.0, dx, road.gd_n0("C"), 7)
    out = V.simulate(x, zr, 50.0, car)
    a = out["attrs"]
    assert a["internal_rate_hz"] == pytest.approx(2000.0)     # the default: 36 x 55.6 Hz
    assert a["decimation"] == 36
    fs = a["output_rate_hz"]
    assert fs == pytest.approx(50 / 3.6 / dx)
    hop = max(f for lab, f in _mode_hz(car).items() if "axle hop" in lab)
    assert hop < a["antialias_cutoff_hz"] < fs / 2        # 11.4 < 22.2 < 27.8 Hz: hop is logged
    for key in ("accel_sprung_mps2", "accel_pitch_radps2", "accel_front_axle_mps2",
                "accel_rear_axle_mps2", "accel_seat_mps2", "disp_sprung_m"):
        assert out[key].shape == x.shape and np.all(np.isfinite(out[key]))
    assert 0.1 < np.std(out["accel_sprung_mps2"]) < 3.0        # m/s^2 on a class C road
    assert np.std(out["accel_front_axle_mps2"]) > 5 * np.std(out["accel_sprung_mps2"])
    # 2 kHz is enough for the 11 Hz hop: away from the zero-phase filter's end effects
    # (last ~10 samples), 8 kHz changes the channels by < 1e-3 of their rms (measured here:
    # 1.6e-4 body, 5.1e-4 rear axle; the wheelbase 2.814 m is off the internal grid)
    fine = V.simulate(x, zr, 50.0, car, internal_rate_hz=8000)
    inner = slice(20, -20)
    for key in ("accel_sprung_mps2", "accel_front_axle_mps2", "accel_rear_axle_mps2",
                "accel_seat_mps2"):
        err = np.max(np.abs(out[key][inner] - fine[key][inner])) / np.std(fine[key])
        assert err < 1e-3, key


def test_passenger_car_cli_vehicle_json():
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "roadpipe.applications.cli", "vehicle", "--vehicle",
                        "passenger_car", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["vehicle"] == "passenger_car_lpp_8dof"
    assert out["wheelbase_m"] == pytest.approx(2.814)
    f = dict(zip(out["labels"], out["modes_hz"]))
    assert 0.9 < f["bounce"] < 1.5 and 10.0 < f["front axle hop"] < 15.0
