"""Analysis of sweep ledgers: loading, statistics, figures, tables, the report.

Reads the SQLite ledger a sweep writes (docs/ledger.md) and never imports
torch or the ``sweep`` package. Entry points: :func:`analysis.report.write_report`
and ``python -m analysis PATH [--out DIR]``.

Figures are explicit :class:`matplotlib.figure.Figure` objects, never pyplot
ones, and are saved through matplotlib's Agg (PNG) and SVG canvases; so the
package needs no display and leaves the caller's pyplot backend alone.
"""
