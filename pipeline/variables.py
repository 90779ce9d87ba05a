"""The one table of output variables: name -> dims, long_name, units, the paper's symbol.

Every dataset is built from it (:func:`attrs_for`), and the report takes its axis labels from the
same entries, so files, figures and docs cannot drift apart.  Weights are absolute, in the unit the
grain weight ``w0`` is given in (``weight_unit``); depths in layers, positions in bead spacings
(:mod:`pipeline.units`: every ``units`` string parses with its pint registry).  Point dimensions (the sweep axes) come first:
``POINT_DIMS``.
"""

from __future__ import annotations

from dataclasses import dataclass

from .units import DEPTH, DIMENSIONLESS as ONE, LENGTH, WEIGHT, power

WEIGHT2 = power(WEIGHT, 2)
INV_WEIGHT = f"1/{WEIGHT}"
DIFFUSIVITY = f"{power(LENGTH, 2)}/{DEPTH}"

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
    "depth": Var(("depth_index",), "depth below the top layer", DEPTH, "t"),
    "scaled_depth": Var(("depth_index",), "depth in units of L^2", ONE, "t/L^2"),
    "position": Var(("parity", "site", "axis"), "bead position (walls at 0 and wall_span)", LENGTH, "x"),
    "scaled_position": Var(("parity", "site", "axis"), "bead position over the scale length L_s (wall span; disk: over R_eff, from the axis)", ONE, "x/L_s"),
    "v_edge": Var(("v_edge",), "histogram bin edge of the normalised weight", ONE, "v"),
    # per realisation
    "realisation_weight": Var(("realisation", "depth_index"), "spatial mean weight of one realisation (eq. c1 before the average)", WEIGHT, "W_r(t)"),
    "realisation_absorbed": Var(("realisation", "depth_index"), "cumulative weight absorbed by the walls, one realisation", WEIGHT, "A_r(t)"),
    "realisation_profile": Var(("realisation", "parity", "site"), "window-averaged weight profile of one realisation", WEIGHT, "<w_i>_r"),
    "realisation_histogram": Var(("realisation", "v_bin"), "counts of the normalised weight v over the window, one realisation", ONE),
    "realisation_mean_sq": Var(("realisation",), "window average of the bead mean of w^2, one realisation (for the width)", WEIGHT2, "<(1/n) sum_i w_i^2>_r"),
    # derived over realisations
    "mean_weight": Var(("depth_index",), "global mean weight (eq. c1)", WEIGHT, "W(t)"),
    "mean_weight_se": Var(("depth_index",), "standard error of the global mean weight", WEIGHT, "se W(t)"),
    "weight_variance": Var(("depth_index",), "variance over realisations of the spatially averaged weight", WEIGHT2, "Delta W^2(t)"),
    "weight_variance_se": Var(("depth_index",), "standard error of Delta W^2 (from the fourth moment)", WEIGHT2, "se Delta W^2"),
    "mean_absorbed": Var(("depth_index",), "mean cumulative absorbed weight", WEIGHT, "A(t)"),
    "n_realisations": Var((), "realisations merged", ONE, "R"),
    "conservation_residual": Var((), "largest relative conservation residual |sum w + absorbed - injected| / injected", ONE),
    "site_updates": Var((), "bead updates spent (L^d x layers x realisations)", ONE),
    "window_start": Var((), "first layer of the stationary window", DEPTH, "t_0"),
    "window_stop": Var((), "layer after the last of the stationary window", DEPTH, "t_1"),
    "mc_window_start": Var((), "first layer of the window the Monte Carlo sampled: window_start, or earlier where initial_layer is stationary_mean", DEPTH),
    "mc_window_stop": Var((), "layer after the last of the window the Monte Carlo sampled", DEPTH),
    "window_layers": Var(("parity",), "sampled layers of each parity in the window", ONE),
    "window_stride": Var((), "the window's profile and histogram sample every window_stride-th layer", DEPTH),
    # window profile (sufficient statistics and derived)
    "profile_sum": Var(("parity", "site"), "sum over realisations and window layers of w_i", WEIGHT),
    "profile_sum_sq": Var(("parity", "site"), "sum over realisations and window layers of w_i^2", WEIGHT2),
    "profile_rmean_sum_sq": Var(("parity", "site"), "sum over realisations of the squared window average of w_i", WEIGHT2),
    "profile": Var(("parity", "site"), "stationary mean weight profile (window average)", WEIGHT, "<w_i>"),
    "profile_se": Var(("parity", "site"), "standard error of the stationary profile (over realisations)", WEIGHT, "se <w_i>"),
    "local_variance": Var(("parity", "site"), "variance of the local weight in the window", WEIGHT2, "<w_i^2> - <w_i>^2"),
    # exact moments (model/exact.py): no statistical error
    "exact_mean_weight": Var(("depth_index",), "global mean weight, exact (eq. c1)", WEIGHT, "W(t)"),
    "exact_weight_variance": Var(("depth_index",), "variance of the spatially averaged weight, exact (up to the covariance march's depth, 2 L_s^2 with walls; NaN deeper)", WEIGHT2, "Delta W^2(t)"),
    "exact_absorbed": Var(("depth_index",), "mean cumulative absorbed weight, exact", WEIGHT, "A(t)"),
    "exact_profile": Var(("parity", "site"), "stationary mean weight profile, exact", WEIGHT, "<w_i>"),
    "exact_local_variance": Var(("parity", "site"), "stationary local variance, exact", WEIGHT2, "Var w_i"),
    "exact_saturation_weight": Var((), "stationary global mean weight (parity average), exact", WEIGHT, "W_s"),
    "exact_stationary_weight_variance": Var((), "stationary Delta W^2 (parity average), exact", WEIGHT2, "Delta W_s^2"),
    "exact_mean_local_variance": Var((), "stationary mean local variance, exact", WEIGHT2),
    "exact_mean_local_variance_t": Var(("depth_index",), "mean local variance at depth t, exact", WEIGHT2),
    "exact_slowest_mode_depth": Var((), "layers per e-fold of the slowest mode of the mean (period map's leading eigenvalue), exact", DEPTH, "tau_1"),
    "exact_periodic_v_variance": Var((), "window average of Var v, v = w / (w0 (t + 1)), periodic walls, exact", ONE, "Var v"),
    "exact_nn_correlation": Var((), "stationary correlation coefficient of neighbouring beads of a layer, exact", ONE),
    # distribution
    "histogram_counts": Var(("v_bin",), "counts of the normalised weight v over the window", ONE),
    "histogram_outside": Var(("side",), "counts below the first / above the last bin edge", ONE),
    "pdf": Var(("v_bin",), "probability density of the normalised weight", ONE, "P(v)"),
    "pdf_se": Var(("v_bin",), "standard error of P(v) (Poisson, ignoring correlations between layers)", ONE),
    "continuum_gamma": Var((), "Gamma of the coarse-grained eq. 7 (lambda = 1), per axis", DIFFUSIVITY, "Gamma"),
    "wall_span": Var((), "distance between opposite walls (disk: diameter)", LENGTH, "L_w"),
    "scale_length": Var((), "the length scenes scale by: wall span L_w (chain, box), effective radius R_eff = sqrt(n/pi) + 1/2 (disk)", LENGTH, "L_s"),
    "dimension": Var((), "horizontal dimension of the lattice", ONE, "d"),
    "neighbours": Var((), "beads below each bead", ONE, "N"),
    "v_scale": Var((), "v = w * v_scale (absorbing), or w * v_scale / (t + 1) (periodic)", INV_WEIGHT),
}


def attrs_for(name: str) -> dict[str, str]:
    v = VARIABLES[name]
    a = {"long_name": v.long_name, "units": v.units}
    if v.symbol:
        a["symbol"] = v.symbol
    if v.description:
        a["description"] = v.description
    return a
