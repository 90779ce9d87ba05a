"""The one table of output variables: name -> dims, long_name, units, the paper's symbol.

Every dataset is built from it (:func:`attrs_for`), and the report takes its axis labels from the
same entries, so files, figures and docs cannot drift apart.  Weights are in units of the grain
weight ``w0`` (``units: "w0"``); depths in layers.  Point dimensions (the sweep axes) come first:
``POINT_DIMS``.
"""

from __future__ import annotations

from dataclasses import dataclass

POINT_DIMS = ("lattice", "L", "boundary", "q_dist", "w0")


@dataclass(frozen=True)
class Var:
    dims: tuple[str, ...]  # beyond POINT_DIMS
    long_name: str
    units: str
    symbol: str = ""
    description: str = ""


VARIABLES: dict[str, Var] = {
    # coordinates
    "depth": Var(("depth_index",), "depth below the top layer", "layers", "t"),
    "scaled_depth": Var(("depth_index",), "depth in units of L^2", "1", "t/L^2"),
    "position": Var(("parity", "site", "axis"), "bead position (walls at 0 and wall_span)", "bead spacings", "x"),
    "scaled_position": Var(("parity", "site", "axis"), "bead position over the scale length L_s (wall span; disk: over R_eff, from the axis)", "1", "x/L_s"),
    "v_edge": Var(("v_edge",), "histogram bin edge of the normalised weight", "1", "v"),
    # per realisation
    "realisation_weight": Var(("realisation", "depth_index"), "spatial mean weight of one realisation (eq. c1 before the average)", "w0", "W_r(t)"),
    "realisation_absorbed": Var(("realisation", "depth_index"), "cumulative weight absorbed by the walls, one realisation", "w0", "A_r(t)"),
    "realisation_profile": Var(("realisation", "parity", "site"), "window-averaged weight profile of one realisation", "w0", "<w_i>_r"),
    "realisation_histogram": Var(("realisation", "v_bin"), "counts of the normalised weight v over the window, one realisation", "1"),
    "realisation_mean_sq": Var(("realisation",), "window average of the bead mean of w^2, one realisation (for the width)", "w0^2", "<(1/n) sum_i w_i^2>_r"),
    # derived over realisations
    "mean_weight": Var(("depth_index",), "global mean weight (eq. c1)", "w0", "W(t)"),
    "mean_weight_se": Var(("depth_index",), "standard error of the global mean weight", "w0", "se W(t)"),
    "weight_variance": Var(("depth_index",), "variance over realisations of the spatially averaged weight", "w0^2", "Delta W^2(t)"),
    "weight_variance_se": Var(("depth_index",), "standard error of Delta W^2 (from the fourth moment)", "w0^2", "se Delta W^2"),
    "mean_absorbed": Var(("depth_index",), "mean cumulative absorbed weight", "w0", "A(t)"),
    "n_realisations": Var((), "realisations merged", "1", "R"),
    "conservation_residual": Var((), "largest relative conservation residual |sum w + absorbed - injected| / injected", "1"),
    "site_updates": Var((), "bead updates spent (L^d x layers x realisations)", "1"),
    "window_start": Var((), "first layer of the stationary window", "layers", "t_0"),
    "window_stop": Var((), "layer after the last of the stationary window", "layers", "t_1"),
    "window_layers": Var(("parity",), "sampled layers of each parity in the window", "1"),
    "window_stride": Var((), "the window's profile and histogram sample every window_stride-th layer", "layers"),
    # window profile (sufficient statistics and derived)
    "profile_sum": Var(("parity", "site"), "sum over realisations and window layers of w_i", "w0"),
    "profile_sum_sq": Var(("parity", "site"), "sum over realisations and window layers of w_i^2", "w0^2"),
    "profile_rmean_sum_sq": Var(("parity", "site"), "sum over realisations of the squared window average of w_i", "w0^2"),
    "profile": Var(("parity", "site"), "stationary mean weight profile (window average)", "w0", "<w_i>"),
    "profile_se": Var(("parity", "site"), "standard error of the stationary profile (over realisations)", "w0", "se <w_i>"),
    "local_variance": Var(("parity", "site"), "variance of the local weight in the window", "w0^2", "<w_i^2> - <w_i>^2"),
    # exact moments (model/exact.py): no statistical error
    "exact_mean_weight": Var(("depth_index",), "global mean weight, exact (eq. c1)", "w0", "W(t)"),
    "exact_weight_variance": Var(("depth_index",), "variance of the spatially averaged weight, exact", "w0^2", "Delta W^2(t)"),
    "exact_absorbed": Var(("depth_index",), "mean cumulative absorbed weight, exact", "w0", "A(t)"),
    "exact_profile": Var(("parity", "site"), "stationary mean weight profile, exact", "w0", "<w_i>"),
    "exact_local_variance": Var(("parity", "site"), "stationary local variance, exact", "w0^2", "Var w_i"),
    "exact_saturation_weight": Var((), "stationary global mean weight (parity average), exact", "w0", "W_s"),
    "exact_stationary_weight_variance": Var((), "stationary Delta W^2 (parity average), exact", "w0^2", "Delta W_s^2"),
    "exact_mean_local_variance": Var((), "stationary mean local variance, exact", "w0^2"),
    "exact_mean_local_variance_t": Var(("depth_index",), "mean local variance at depth t, exact", "w0^2"),
    "exact_slowest_mode_depth": Var((), "layers per e-fold of the slowest mode of the mean (period map's leading eigenvalue), exact", "layers", "tau_1"),
    "exact_periodic_v_variance": Var((), "window average of Var v, v = w / (w0 (t + 1)), periodic walls, exact", "1", "Var v"),
    "exact_nn_correlation": Var((), "stationary correlation coefficient of neighbouring beads of a layer, exact", "1"),
    # distribution
    "histogram_counts": Var(("v_bin",), "counts of the normalised weight v over the window", "1"),
    "histogram_outside": Var(("side",), "counts below the first / above the last bin edge", "1"),
    "pdf": Var(("v_bin",), "probability density of the normalised weight", "1", "P(v)"),
    "pdf_se": Var(("v_bin",), "standard error of P(v) (Poisson, ignoring correlations between layers)", "1"),
    "continuum_gamma": Var((), "Gamma of the coarse-grained eq. 7 (lambda = 1), per axis", "bead spacings^2 per layer", "Gamma"),
    "wall_span": Var((), "distance between opposite walls (disk: diameter)", "bead spacings", "L_w"),
    "scale_length": Var((), "the length scenes scale by: wall span L_w (chain, box), effective radius R_eff = sqrt(n/pi) + 1/2 (disk)", "bead spacings", "L_s"),
    "dimension": Var((), "horizontal dimension of the lattice", "1", "d"),
    "neighbours": Var((), "beads below each bead", "1", "N"),
    "v_scale": Var((), "v = w * v_scale (absorbing), or w * v_scale / (t + 1) (periodic)", "1/w0"),
}


def attrs_for(name: str) -> dict[str, str]:
    v = VARIABLES[name]
    a = {"long_name": v.long_name, "units": v.units}
    if v.symbol:
        a["symbol"] = v.symbol
    if v.description:
        a["description"] = v.description
    return a
