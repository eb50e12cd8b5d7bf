"""The cell2d_full rest state (a steady state, noise off) across radial grids at one m_f0: m_b, theta
and the unbinding rate delta_m(a) at cell centres r, the flow's convergence rate k = -v_r/r, the total
bound myosin.  Usage: .venv/bin/python runs/cell2d_full/rest_probe.py M_F0 8x16,16x16,...  (docs/cell2d.md)"""
import sys
import numpy as np
from petsccell import study
study.init()
from petsccell.studies.cell2d_full import maker_mf, tokens_of  # noqa: E402
from petsccell.rest2d import RestFamily  # noqa: E402
from petsccell import laws  # noqa: E402
mf = float(sys.argv[1])
for g in sys.argv[2].split(","):
    Nr, Nphi = (int(v) for v in g.split("x"))
    fam = RestFamily(maker_mf(tokens_of(["experiment"], [])), Nr, Nphi)
    A, x = fam.state(mf)
    m = A.model
    P = m.P
    f, _ = A.unpack(x)
    R = float(np.sqrt(2.0 * f["S"][-1, 0]))
    ph0 = m.pg.phi[0]
    vr = f["v_x"][:, 0] * np.cos(ph0) + f["v_y"][:, 0] * np.sin(ph0)
    _mf, mb = m.concentrations(f)
    th = f["theta"][:, 0]
    dm, _ = laws.myosin_unbinding_quadratic(P.a_max * th, P)
    rc = m.pg.rho * R
    k = -vr / rc
    j = [0, 1, 2, Nr // 8, Nr // 4, Nr // 2]
    print(f"{g}: R = {R:.4f}; r: {np.round(rc[j], 4)}; m_b: {np.round(mb[j, 0], 3)}; theta: {np.round(th[j], 4)}; "
          f"k=-v_r/r: {np.round(k[j], 4)}; delta_m: {np.round(np.ravel(dm)[j], 4)}; "
          f"int m_b dA: {np.sum(mb[:, 0] * m.pg.area_weights()[:, 0] * f['S'][-1, 0] * m.pg.Nphi):.3f}", flush=True)
