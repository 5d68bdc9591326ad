"""Pictures of a plan: profile plots (matplotlib) and the 3-D animation (meshcat), both lazy.

Modules: :mod:`~hstraj.viz.plotting` (`plot_profiles`, `plot_comparison`),
:mod:`~hstraj.viz.animation` (`export_html`, `export_result_html`).
"""
