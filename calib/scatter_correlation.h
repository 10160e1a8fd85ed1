// How far along a curve the scatter of several curves about their mean stays correlated: the
// estimator shared by the seed ensembles (uq/bands.h, the model's scatter) and the measured sets
// built from single-specimen curves (calib/measured_specimens.h, the laboratory's scatter), so that
// the two lengths are measured alike and can be compared.
#pragma once

#include <cmath>
#include <cstddef>
#include <functional>
#include <optional>
#include <vector>

namespace stalk {

/// How far along the curve the members' scatter stays correlated.
struct CorrelationLength {
    double length = NAN;  ///< [grid units]; NAN when no pair of points has spread
    bool reached = false; ///< false: no distance bin fell to 1/e, length is the largest distance (a lower bound)
    long pairs = 0;       ///< point pairs used (same branch, both with spread)
};

/// The distance at which the mean correlation of two points' deviations from the mean falls to 1/e:
/// for a correlation exp(-d / l), l itself. `curves` is [member][point] on `grid` (branch per point:
/// 0 loading, 1 unloading; empty = all loading), `mean` and `sd` the pointwise mean and sample sd
/// (n - 1) of the members. Pairs of one branch whose points both have spread are binned by distance
/// (bins of the loading grid's median spacing h, centred on multiples of h); walking out from (0, 1),
/// the first bin below 1/e is interpolated against the one before, in ln(correlation) when both are
/// positive (exact for the exponential), else linearly. Returns the default (NAN, no pairs) for fewer
/// than 2 members or points, or sizes that do not match.
CorrelationLength correlation_length(const std::vector<double>& grid, const std::vector<int>& branch,
                                     const std::vector<std::vector<double>>& curves, const std::vector<double>& mean,
                                     const std::vector<double>& sd);

/// The same walk over any pairwise correlation: `corr(i, j)` (i < j, same branch) gives the correlation of
/// points i and j, or nothing when the pair has none (a point without spread). Used for the part of a
/// measured scatter the model's own scatter leaves (calib/diagnose.h noise_covariance).
CorrelationLength correlation_length_of(const std::vector<double>& grid, const std::vector<int>& branch,
                                        const std::function<std::optional<double>(std::size_t, std::size_t)>& corr);

}  // namespace stalk
