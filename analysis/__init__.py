"""Report drivers, one thin module per folder in ``reports/``.

Each wires toolbox computations to one report and exposes ``main(argv) -> int``. Every driver
computes the numbers with the library, fills its templates in ``analysis/templates/`` (the
words; each finding's phrase chosen from the numbers, :class:`toolbox.reporting.ReportTemplate`)
and draws its figures with :mod:`toolbox.plotting`. ``compare``'s templates are many
(``compare*.md``, a section each), and their values and phrase choices stand apart in
``analysis/compare_words.py``.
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
