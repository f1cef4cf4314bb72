"""Print pcsim's identification next to the paper's (Tables 10, 11, 5, 6 and Eq. 29).

Run from the repository root:  python benchmarks/pantograph_vs_paper.py
The figures in docs/pantograph.md come from this script.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import numpy as np  # noqa: E402
from support.pantograph_paper_reference import PAPER  # noqa: E402

from pantograph_fmu import identify as idf  # noqa: E402


def main() -> None:
    r = idf.identify()
    t10 = np.array(PAPER["table10"], dtype=float)
    printed_coded = idf.to_coded(t10[:, :4])
    print("Table 10 vs pcsim (Y = |f1-6.5| + |f2-10|, Hz)")
    print(" run  coded(printed)                 Y_paper  Y@printed  f1     f2      "
          "Y@1.414(ours)")
    y_printed = []
    for i, row in enumerate(t10):
        f1, f2 = idf.peaks(row[:4])
        y = abs(f1 - 6.5) + abs(f2 - 10.0)
        y_printed.append(y)
        ours = r["design"][i]["Y_true"]
        print(f"{i + 1:4d}  {np.array2string(printed_coded[i], precision=3):30s} "
              f"{row[4]:7.4f}  {y:8.4f}  {f1:6.3f} {f2:6.3f}  {ours:8.4f}")
    y_printed = np.array(y_printed)
    d = y_printed - t10[:, 4]
    print(f"Y@printed - Y_paper: mean {d.mean():+.4f}, max |.| {np.abs(d).max():.4f}, "
          f"rms {np.sqrt(np.mean(d**2)):.4f} Hz")
    ours = np.array([x["Y_true"] for x in r["design"]])
    d2 = ours[:17] - t10[:17, 4]
    print(f"factorial+centre runs (same points): ours - paper mean {d2.mean():+.4f}, "
          f"max |.| {np.abs(d2).max():.4f} Hz")

    Xc = idf.ccd_design()
    fit_paperY = idf.fit_surface(Xc, t10[:, 4])
    fit_paperY_printed = idf.fit_surface(printed_coded, t10[:, 4])
    print("\nCoefficients (coded)       Eq.29   ours   TableY@1.414  TableY@printed-coding")
    for n in idf.term_names():
        e = PAPER["eq29"].get(n)
        es = f"{e:7.4f}" if e is not None else "      -"
        print(f"  {n:10s}  {es}  {r['coefficients'][n]:7.4f}  "
              f"{fit_paperY.coefficients()[n]:7.4f}  {fit_paperY_printed.coefficients()[n]:7.4f}")
    print("\nANOVA          Table11   ours   TableY@1.414  TableY@printed")
    a = r["anova"]
    for key, name in (("regression", "ss_regression"), ("residual", "ss_residual"),
                      ("total", "ss_total")):
        print(f"  SS {key:10s} {PAPER['table11'][name]:6.2f}  {a[key]['ss']:6.3f}  "
              f"{fit_paperY.anova()[key]['ss']:6.3f}  {fit_paperY_printed.anova()[key]['ss']:6.3f}")
    print(f"  R^2            {9.97 / 10.97:6.3f}  {a['r2']:6.3f}  {fit_paperY.r2:6.3f}  "
          f"{fit_paperY_printed.r2:6.3f}")
    print(f"  F (14,10)              {a['regression']['F']:6.2f}  {fit_paperY.f_value:6.2f}")

    so = r["surface_optimum"]
    t5 = PAPER["table5"]
    print("\nOptimum          Table5     ours(surface)  direct")
    for n in idf.VARIABLES:
        print(f"  {n:3s} {t5[n]:10g}  {so['physical'][n]:12.4f}  "
              f"{r['direct_optimum']['physical'][n]:10.4f}")
    print(f"  Y surface pred  {t5['Y_optimum']:8.4f}  {so['Y_surface']:12.4f}")
    print(f"  Y true                    {so['Y_true']:12.4f}  "
          f"{r['direct_optimum']['Y_true']:10.4f}")
    paper_opt = [t5[n] for n in idf.VARIABLES]
    pf = idf.peaks(paper_opt)
    print(f"  paper's optimum on the true model: Y = {idf.objective(paper_opt):.4f}, "
          f"peaks {pf[0]:.3f} / {pf[1]:.3f} Hz; surface of ours predicts "
          f"{float(idf.fit_surface(Xc, ours).predict(idf.to_coded(paper_opt))[0]):.4f}; "
          "fit of Table 10's Y predicts "
          f"{float(fit_paperY.predict(idf.to_coded(paper_opt))[0]):.4f}")
    xs_p = idf.minimise_surface(fit_paperY)
    print(f"  SQP on the fit of Table 10's own Y: coded {np.round(xs_p, 3)}, "
          f"predicted {float(fit_paperY.predict(xs_p)[0]):.4f}, true "
          f"{idf.objective(idf.to_physical(xs_p)):.4f}")
    t6 = PAPER["table6"]
    c = r["centre"]
    print("\nPeaks (Hz)       Table6        ours")
    print(f"  original   {t6['original'][0]:5.2f}/{t6['original'][1]:5.2f}   "
          f"{c['f1_hz']:.3f}/{c['f2_hz']:.3f} (centre point)")
    print(f"  optimum    {t6['optimum'][0]:5.2f}/{t6['optimum'][1]:5.2f}   "
          f"{so['f1_hz']:.3f}/{so['f2_hz']:.3f} (our surface optimum), "
          f"{pf[0]:.3f}/{pf[1]:.3f} (paper's optimum), "
          f"{r['direct_optimum']['f1_hz']:.3f}/{r['direct_optimum']['f2_hz']:.3f} (direct)")


if __name__ == "__main__":
    main()
