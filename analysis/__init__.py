"""Report drivers, one thin module per folder in ``reports/``.

Each wires toolbox computations to one report and exposes ``main(argv) -> int``.
"""

#: Report name -> driver module, in the order ``arbiter report all`` runs them.
REPORTS: dict[str, str] = {
    "simulation": "analysis.simulation",
    "compare": "analysis.compare",
    "stability": "analysis.stability",
    "bode": "analysis.bode",
    "figure-eight": "analysis.figure_eight",
}
