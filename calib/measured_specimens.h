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

/// The mean curve of `specimens` (>= 2 curves of one test, x in one unit) on the common grid:
/// y = pointwise mean, y_sd = pointwise sample sd (n - 1), n_specimens = their count,
/// sd_correlation_length = the estimated length (0 when no two points have spread; a lower bound,
/// the longest distance, when the correlation never falls to 1/e); metadata["specimens"] records
/// count, grid_step, the estimate (value, reached, pairs) and the source files. x_quantity,
/// y_quantity, x_unit and test are the first specimen's. `grid_step` [x unit] >= 0.
/// Throws SpecimenError for fewer than 2 specimens, mixed tests or units, a specimen without
/// loading points or with too few, a non-monotonic branch, an unloading branch in some specimens
/// only, ranges that do not overlap, a step not smaller than the overlap.
MeasuredCurve mean_of_specimens(const std::vector<MeasuredCurve>& specimens, double grid_step = 0.0);

}  // namespace stalk
