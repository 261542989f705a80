"""Report drivers, one thin module per folder in ``reports/``.

Each wires toolbox computations to one report and exposes ``main(argv) -> int``. The drivers
of ``bode``, ``figure-eight``, ``simulation`` and ``stability`` compute the numbers, fill their
template in ``analysis/templates/`` (the words; each finding's phrase chosen from the numbers,
:class:`toolbox.reporting.ReportTemplate`) and draw their figures with :mod:`toolbox.plotting`;
``compare`` still writes its words in code.
"""

#: Report name -> driver module, in the order ``arbiter report all`` runs them.
REPORTS: dict[str, str] = {
    "simulation": "analysis.simulation",
    "compare": "analysis.compare",
    "stability": "analysis.stability",
    "bode": "analysis.bode",
    "figure-eight": "analysis.figure_eight",
    "tuning": "analysis.tuning",
}
