"""Records between time steps: the BDF (or Rosenbrock) interpolant of all unknowns (petsccell's
default) against its projection onto the algebraic rows (-cell_output_project 1), in accuracy
and cost (issue 16, item 2), and the records' share of the run's CPU (against the same run
with records at the end only).

    .venv/bin/python benchmarks/bench_records.py [--quick] [--repeat K]   (K: the share from the best of K runs each)

For options/simplified.opts (N = 200: `make run`'s case; --quick: N = 100) and
options/polarized.opts (full model, N = 400; not in --quick), each method runs twice with
records every 2 min (in memory): interpolated and projected.  The reference is a TSBDF 5 run at
-ts_rtol/-ts_atol 1e-9 with projected records.  Printed: the largest error of the records'
v_b over the run, relative to max |v_b,ref|, the same at the final time alone, and the CPU
seconds of the run (the projection's cost is the difference).  v_b at the record times is a
value at a time, not a steady state.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

from petsccell import study  # noqa: E402

study.init()
import tscontrol as tc  # noqa: E402

METHODS = [("bdf2 (default), -ts_rtol 1e-5", {"ts_rtol": "1e-5", "ts_atol": "1e-5"}, None, None),
           ("bdf4-1step, -ts_rtol 1e-4", {"ts_bdf_order": "4", "snes_type": "ksponly", "ts_rtol": "1e-4",
                                          "ts_atol": "1e-4"}, None, None),
           ("bdfvar-1step, -ts_rtol 1e-5", {"snes_type": "ksponly", "ts_rtol": "1e-5", "ts_atol": "1e-5"},
            {"kmax": 5}, None),
           ("bdfvar4-1step-reuse (-cell_jacobian_reuse 10), -ts_rtol 3e-4",
            {"snes_type": "ksponly", "ts_rtol": "3e-4", "ts_atol": "3e-4"}, {"kmax": 4}, 10)]


def records(opts, extra, petsc, order=None, project=False, reuse=None):
    st = tc.run_case(opts, list(extra) + (["-cell_output_project", "1"] if project else []), petsc=petsc,
                     order=order, reuse=reuse, keep_records=True)
    t = np.array([r[0] for r in st["records"]])
    v = np.array([r[1] for r in st["records"]])
    return t, v, st


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="simplified N = 100 only")
    ap.add_argument("--repeat", type=int, default=1,
                    help="the share from the best CPU of this many runs with and without records, interleaved")
    a = ap.parse_args(argv)
    cases = [("simplified.opts", ["-cell_N", "100" if a.quick else "200"])]
    if not a.quick:
        cases.append(("polarized.opts", []))
    cmd = ".venv/bin/python benchmarks/bench_records.py" + (" --quick" if a.quick else "") + (
        f" --repeat {a.repeat}" if a.repeat != 1 else "")
    print(study.header("Records between steps: interpolated vs projected", cmd))
    rows = []
    t0 = time.perf_counter()
    for opts, extra in cases:
        label = f"{opts} {' '.join(extra)}".strip()
        tr, vr, sr = records(opts, extra + ["-cell_steady_tol", "0"], {"ts_bdf_order": "5", "ts_rtol": "1e-9",
                                                                        "ts_atol": "1e-9"}, project=True)
        scale = np.max(np.abs(vr))
        print(f"  {label}: reference {len(tr)} records, max |v_b| {scale:.4e} um/min ({sr['cpu_time']:.1f} s)",
              flush=True)
        for name, pe, order, reuse in METHODS:
            out = {}
            for proj in (False, True):
                t, v, st = records(opts, extra + ["-cell_steady_tol", "0"], pe, order, project=proj, reuse=reuse)
                if len(t) != len(tr) or np.max(np.abs(t - tr)) > 1e-9:
                    raise SystemExit(f"bench_records: record times differ ({label}, {name})")
                out[proj] = [np.max(np.abs(v - vr)) / scale, abs(v[-1] - vr[-1]) / abs(vr[-1]), st["cpu_time"],
                             st["residual_evals"], v]
            # the same run without records between 0 and 1500 min: the records' share of the CPU
            # (best of --repeat runs each, interleaved with runs with the interpolated records)
            none = ["-cell_steady_tol", "0", "-cell_output_dt", "1500"]
            c_none = tc.run_case(opts, extra + none, petsc=pe, order=order, reuse=reuse)["cpu_time"]
            for _ in range(a.repeat - 1):
                out[False][2] = min(out[False][2], records(opts, extra + ["-cell_steady_tol", "0"], pe, order,
                                                           reuse=reuse)[2]["cpu_time"])
                c_none = min(c_none, tc.run_case(opts, extra + none, petsc=pe, order=order, reuse=reuse)["cpu_time"])
            share = {p_: (out[p_][2] - c_none) / out[p_][2] for p_ in (False, True)}
            d = np.max(np.abs(out[False][4] - out[True][4])) / scale
            rows.append([label, name, f"{out[False][0]:.2e}", f"{out[True][0]:.2e}", f"{d:.1e}",
                         f"{out[False][1]:.1e}", f"{out[False][2]:.2f}", f"{out[True][2]:.2f}",
                         f"{out[False][3]} / {out[True][3]}", f"{c_none:.2f}",
                         f"{100 * share[False]:.0f} % / {100 * share[True]:.0f} %"])
            print(f"    {name}: interpolated {out[False][0]:.2e}, projected {out[True][0]:.2e} "
                  f"[{time.perf_counter() - t0:.0f} s]", flush=True)
    print()
    print(study.md_table(["case", "method", "records' v_b error, interpolated", "same, projected",
                          "interpolated - projected", "final-time error", "CPU interpolated [s]",
                          "CPU projected [s]", "residuals interp. / proj.", "CPU without records [s]",
                          "records' share of the CPU, interp. / proj. (target <= 10 %)"], rows))
    print("\nErrors: max over the records every 2 min of |v_b - v_b,ref| / max |v_b,ref|, the reference TSBDF 5 at "
          "-ts_rtol/-ts_atol 1e-9 with projected records, -cell_steady_tol 0 (every run to 1500 min).  "
          f"Load average at the end {study.load()}.")


if __name__ == "__main__":
    main()
