"""hpcfdem.report: figures (matplotlib, Agg) and tables from results.

shapes      `hpcfdem report shapes`: error vs nmax, discretisation Weibull, mesh quality
campaign    `hpcfdem report campaign FILE`: the study's figures, results.md, summary.md
study       Figs 3-7 and the crushing-strength Weibull plot from a campaign file
render      Fig. 8: von Mises at the peak and failed faces, rendered from crush outputs
crush_dirs  `hpcfdem crush --out` directories read back (curve, fields, interfaces)
claims      the study's claims, measured, with verdicts
results     results.md: counts, claims table, McDowell, figures, missing datasets
The `hpcfdem report` group that registers them: hpcfdem.cli.report.
"""
