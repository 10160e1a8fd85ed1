// A measured curve built from single-specimen curves, as a testing machine exports them (one file per
// specimen): the mean curve on a common grid, the pointwise sample sd across the specimens, their
// count, and how far along the curve their scatter stays correlated (calib/scatter_correlation.h,
// the estimator the seed ensembles use for the model's own scatter).
//
// Grid, per branch: the loading branch (branch 0, or every point of a file without a branch column)
// from the largest of the specimens' first abscissas to the smallest of their last ones, in steps of
// `grid_step` (0: that overlap / 200); the unloading branch (branch 1), which every specimen or none
// must have, from the smallest of the specimens' turning abscissas down to the largest of their last
// ones, in the same steps. Each specimen is interpolated linearly onto the grid (its loading abscissa
// strictly increasing, its unloading one strictly decreasing); no extrapolation.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "calib/measured_data.h"

namespace stalk {

/// A problem with one specimen curve (`index` into the list) or with the set of them (index -1).
class SpecimenError : public std::invalid_argument {
public:
    SpecimenError(int index, const std::string& rule);
    /// The offending specimen's position in the list, or -1. Default: -1.
    int index = -1;
    /// The rule broken, in words. Default: "".
    std::string rule;
};

/// Half width, in grid points, of the window over which the specimens' variance is pooled for y_sd
/// (mean_of_specimens): with n specimens a pointwise sample sd is off by about 1/sqrt(2 (n - 1)) of itself
/// (32 % for n = 6), and chi2 weights 1/sd^2 would carry that noise. Default 2 (five points).
inline constexpr int kDefaultSdWindow = 2;

/// The mean curve of `specimens` (>= 2 curves of one test, x in one unit) on the common grid:
/// y = pointwise mean, y_sd = the square root of the pointwise sample variance (n - 1) averaged over the
/// `sd_window` grid points either side within the branch (0: the pointwise sd; the window is cut at
/// the branch's ends), n_specimens = their count,
/// sd_correlation_length = the estimated length (from the pointwise sds; 0 when no two points have
/// spread; a lower bound, the longest distance, when the correlation never falls to 1/e);
/// metadata["specimens"] records count, grid_step, sd_window, the pointwise sd ("sd_pointwise"), the
/// estimate (value, reached, pairs) and the source files. x_quantity,
/// y_quantity, x_unit and test are the first specimen's. `grid_step` [x unit] >= 0.
/// Throws SpecimenError for fewer than 2 specimens, mixed tests or units, a specimen without
/// loading points or with too few, a non-monotonic branch, an unloading branch in some specimens
/// only, ranges that do not overlap, a step not smaller than the overlap, a negative window.
MeasuredCurve mean_of_specimens(const std::vector<MeasuredCurve>& specimens, double grid_step = 0.0,
                                int sd_window = kDefaultSdWindow);

/// Whether set.json states the curve's sd_correlation_length (its entry has the key): a stated length is
/// used as it is; otherwise a curve of specimen files carries the loader's estimate, which diagnose
/// replaces by the excess's own (calib/diagnose.h noise_covariance).
bool states_correlation_length(const MeasuredCurve& curve);

/// The values of `curve.specimens` at the curve's own points ([specimen][point]; the loading points
/// from the loading branches, the unloading ones from the unloading branches), interpolated as
/// mean_of_specimens does and held at a branch's end outside it. Empty without specimens.
std::vector<std::vector<double>> specimens_on(const MeasuredCurve& curve);

}  // namespace stalk
