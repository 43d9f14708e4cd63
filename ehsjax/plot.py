"""Figures of ehsjax (matplotlib): the analogues of the paper's Figs. 2-9, sweeps,
tuning histories, Monte Carlo histograms, scenario certificates and falsification.

Every function returns a `matplotlib.figure.Figure`; axes carry units, legends
name the controllers by their `ehsjax.CONTROLLERS` names.
"""

from ._app._paper_figures import fig_approximation as fig_approximation
from ._app._paper_figures import fig_control as fig_control
from ._app._paper_figures import fig_estimates as fig_estimates
from ._app._paper_figures import fig_force as fig_force
from ._app._paper_figures import fig_positive_part as fig_positive_part
from ._app._paper_figures import fig_theta as fig_theta
from ._app._paper_figures import fig_tracking as fig_tracking
from ._app._paper_figures import fig_velocity as fig_velocity
from ._app._study_figures import fig_falsification as fig_falsification
from ._app._study_figures import fig_montecarlo as fig_montecarlo
from ._app._study_figures import fig_scenario as fig_scenario
from ._app._study_figures import fig_sweep as fig_sweep
from ._app._study_figures import fig_tune_history as fig_tune_history

__all__ = [
    "fig_approximation", "fig_control", "fig_estimates", "fig_falsification", "fig_force", "fig_montecarlo",
    "fig_positive_part", "fig_scenario", "fig_sweep", "fig_theta", "fig_tracking", "fig_tune_history", "fig_velocity",
]
