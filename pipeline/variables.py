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
    "scaled_depth": Var(("depth_index",), "depth over L_s^2", ONE, "t/L_s^2", description="depth t over the squared scale length L_s (the wall span; disk: R_eff), as every figure scales it"),
    "position": Var(("parity", "site", "axis"), "bead position", LENGTH, "x", description="bead position; walls at 0 and wall_span"),
    "scaled_position": Var(("parity", "site", "axis"), "bead position over L_s", ONE, "x/L_s", description="bead position over the scale length L_s (wall span; disk: over R_eff, from the axis)"),
    "v_edge": Var(("v_edge",), "bin edge of v", ONE, "v", description="histogram bin edge of the normalised weight v"),
    # per realisation
    "realisation_weight": Var(("realisation", "depth_index"), "mean weight W_r(t) of a realisation", WEIGHT, "W_r(t)", description="spatial mean weight of one realisation (eq. c1 before the average)"),
    "realisation_absorbed": Var(("realisation", "depth_index"), "absorbed weight A_r(t) of a realisation", WEIGHT, "A_r(t)", description="cumulative weight absorbed by the walls, one realisation"),
    "realisation_profile": Var(("realisation", "parity", "site"), "window profile of a realisation", WEIGHT, "<w_i>_r", description="window-averaged weight profile of one realisation"),
    "realisation_histogram": Var(("realisation", "v_bin"), "counts of v, one realisation", ONE, description="counts of the normalised weight v over the window, one realisation"),
    "realisation_mean_sq": Var(("realisation",), "window mean of w^2, one realisation", WEIGHT2, "<(1/n) sum_i w_i^2>_r", description="window average of the bead mean of w^2, one realisation (for the width)"),
    # derived over realisations
    "mean_weight": Var(("depth_index",), "mean weight W(t)", WEIGHT, "W(t)", description="global mean weight (eq. c1)"),
    "mean_weight_se": Var(("depth_index",), "standard error of W(t)", WEIGHT, "se W(t)", description="standard error of the global mean weight, over realisations"),
    "weight_variance": Var(("depth_index",), "Delta W^2(t)", WEIGHT2, "Delta W^2(t)", description="variance over realisations of the spatially averaged weight (eq. c2)"),
    "weight_variance_se": Var(("depth_index",), "standard error of Delta W^2(t)", WEIGHT2, "se Delta W^2", description="standard error of Delta W^2 at each depth (from the fourth moment over realisations); a window average of it is not the error of the stationary Delta W^2, whose depths are correlated: resample realisations (pipeline.analyse)"),
    "mean_absorbed": Var(("depth_index",), "absorbed weight A(t)", WEIGHT, "A(t)", description="mean cumulative weight absorbed by the walls"),
    "n_realisations": Var((), "realisations merged", ONE, "R"),
    "conservation_residual": Var((), "conservation residual", ONE, description="largest relative conservation residual |sum w + absorbed - injected| / injected"),
    "site_updates": Var((), "bead updates", ONE, description="bead updates spent (L^d x layers x realisations)"),
    "window_start": Var((), "window start", DEPTH, "t_0", description="first layer of the stationary window"),
    "window_stop": Var((), "window stop", DEPTH, "t_1", description="layer after the last of the stationary window"),
    "mc_window_start": Var((), "Monte Carlo window start", DEPTH, description="first layer of the window the Monte Carlo sampled: window_start, or earlier where initial_layer is stationary_mean"),
    "mc_window_stop": Var((), "Monte Carlo window stop", DEPTH, description="layer after the last of the window the Monte Carlo sampled"),
    "window_layers": Var(("parity",), "sampled window layers", ONE, description="sampled layers of each parity in the window"),
    "window_stride": Var((), "window stride", DEPTH, description="the window's profile and histogram sample every window_stride-th layer"),
    # window profile (sufficient statistics and derived)
    "profile_sum": Var(("parity", "site"), "sum of w_i", WEIGHT, description="sum over realisations and window layers of w_i"),
    "profile_sum_sq": Var(("parity", "site"), "sum of w_i^2", WEIGHT2, description="sum over realisations and window layers of w_i^2"),
    "profile_rmean_sum_sq": Var(("parity", "site"), "sum of squared realisation means", WEIGHT2, description="sum over realisations of the squared window average of w_i"),
    "profile": Var(("parity", "site"), "stationary profile <w_i>", WEIGHT, "<w_i>", description="stationary mean weight profile (window average)"),
    "profile_se": Var(("parity", "site"), "standard error of <w_i>", WEIGHT, "se <w_i>", description="standard error of the stationary profile, over realisations (each bead on its own; neighbouring beads are correlated)"),
    "local_variance": Var(("parity", "site"), "local variance of w_i", WEIGHT2, "<w_i^2> - <w_i>^2", description="variance of the local weight in the window"),
    # exact moments (model/exact.py): no statistical error
    "exact_mean_weight": Var(("depth_index",), "W(t), exact", WEIGHT, "W(t)", description="global mean weight, exact (eq. c1)"),
    "exact_weight_variance": Var(("depth_index",), "Delta W^2(t), exact", WEIGHT2, "Delta W^2(t)", description="variance of the spatially averaged weight, exact (up to the covariance march's depth, 2 L_s^2 with walls; NaN deeper)"),
    "exact_absorbed": Var(("depth_index",), "A(t), exact", WEIGHT, "A(t)", description="mean cumulative absorbed weight, exact"),
    "exact_profile": Var(("parity", "site"), "stationary profile, exact", WEIGHT, "<w_i>", description="stationary mean weight profile, exact"),
    "exact_local_variance": Var(("parity", "site"), "stationary Var w_i, exact", WEIGHT2, "Var w_i", description="stationary local variance, exact"),
    "exact_saturation_weight": Var((), "W_s, exact", WEIGHT, "W_s", description="stationary global mean weight (parity average), exact"),
    "exact_stationary_weight_variance": Var((), "stationary Delta W^2, exact", WEIGHT2, "Delta W_s^2", description="stationary Delta W^2 (parity average), exact"),
    "exact_mean_local_variance": Var((), "stationary mean Var w_i, exact", WEIGHT2, description="stationary mean local variance, exact"),
    "exact_mean_local_variance_t": Var(("depth_index",), "mean Var w_i(t), exact", WEIGHT2, description="mean local variance at depth t, exact"),
    "exact_slowest_mode_depth": Var((), "slowest mode tau_1, exact", DEPTH, "tau_1", description="layers per e-fold of the slowest mode of the mean (period map's leading eigenvalue), exact"),
    "exact_periodic_v_variance": Var((), "Var v, periodic, exact", ONE, "Var v", description="window average of Var v, v = w / (w0 (t + 1)), periodic walls, exact"),
    "exact_nn_correlation": Var((), "neighbour correlation, exact", ONE, description="stationary correlation coefficient of neighbouring beads of a layer, exact"),
    # distribution
    "histogram_counts": Var(("v_bin",), "counts of v", ONE, description="counts of the normalised weight v over the window"),
    "histogram_outside": Var(("side",), "counts outside the bins", ONE, description="counts below the first / above the last bin edge"),
    "pdf": Var(("v_bin",), "P(v)", ONE, "P(v)", description="probability density of the normalised weight"),
    "pdf_se": Var(("v_bin",), "Poisson error of P(v), a lower bound", ONE, description="Poisson standard error of P(v), which treats the beads and layers of the window as independent: a lower bound (they are correlated); the report's errors resample realisations (realisation_histogram)"),
    "continuum_gamma": Var((), "Gamma of eq. 7", DIFFUSIVITY, "Gamma", description="Gamma of the coarse-grained eq. 7 (lambda = 1), per axis"),
    "wall_span": Var((), "wall span L_w", LENGTH, "L_w", description="distance between opposite walls (disk: diameter)"),
    "scale_length": Var((), "scale length L_s", LENGTH, "L_s", description="the length scenes scale by: wall span L_w (chain, box), effective radius R_eff = sqrt(n/pi) + 1/2 (disk)"),
    "dimension": Var((), "dimension d", ONE, "d", description="horizontal dimension of the lattice"),
    "neighbours": Var((), "beads below each bead N", ONE, "N", description="beads below each bead"),
    "v_scale": Var((), "scale of v", INV_WEIGHT, description="v = w * v_scale (absorbing), or w * v_scale / (t + 1) (periodic)"),
}


def attrs_for(name: str) -> dict[str, str]:
    v = VARIABLES[name]
    a = {"long_name": v.long_name, "units": v.units}
    if v.symbol:
        a["symbol"] = v.symbol
    if v.description:
        a["description"] = v.description
    return a
