#include "calib/scatter_correlation.h"

#include <algorithm>
#include <cstddef>

namespace stalk {

CorrelationLength correlation_length(const std::vector<double>& grid, const std::vector<int>& branch,
                                     const std::vector<std::vector<double>>& curves, const std::vector<double>& mean,
                                     const std::vector<double>& sd) {
    const std::size_t n = grid.size(), m = curves.size();
    if (n < 2 || m < 2 || mean.size() != n || sd.size() != n || (!branch.empty() && branch.size() != n)) return {};
    for (const auto& c : curves)
        if (c.size() != n) return {};
    return correlation_length_of(grid, branch, [&](std::size_t i, std::size_t j) -> std::optional<double> {
        if (!(sd[i] > 0) || !(sd[j] > 0)) return std::nullopt;
        double c = 0;
        for (std::size_t k = 0; k < m; ++k) c += (curves[k][i] - mean[i]) * (curves[k][j] - mean[j]);
        return c / (static_cast<double>(m - 1) * sd[i] * sd[j]);
    });
}

CorrelationLength correlation_length_of(const std::vector<double>& grid, const std::vector<int>& branch,
                                        const std::function<std::optional<double>(std::size_t, std::size_t)>& corr) {
    CorrelationLength out;
    const std::size_t n = grid.size();
    if (n < 2 || (!branch.empty() && branch.size() != n)) return out;
    std::vector<double> steps;  // the loading grid's spacing
    for (std::size_t j = 1; j < n; ++j)
        if ((branch.empty() || (branch[j] == 0 && branch[j - 1] == 0)) && grid[j] > grid[j - 1])
            steps.push_back(grid[j] - grid[j - 1]);
    if (steps.empty()) return out;
    std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2), steps.end());
    const double h = steps[steps.size() / 2];
    const auto branch_of = [&](std::size_t j) { return branch.empty() ? 0 : branch[j]; };
    std::vector<double> corr_sum, dist_sum;
    std::vector<long> count;
    for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t j = i + 1; j < n; ++j) {
            if (branch_of(j) != branch_of(i)) continue;
            const double d = std::abs(grid[j] - grid[i]);
            const std::size_t b = static_cast<std::size_t>(std::lround(d / h));
            if (b == 0) continue;  // a repeated abscissa (the other branch's turning point): no distance
            const std::optional<double> c = corr(i, j);
            if (!c) continue;
            if (b >= count.size()) corr_sum.resize(b + 1, 0.0), dist_sum.resize(b + 1, 0.0), count.resize(b + 1, 0);
            corr_sum[b] += *c;
            dist_sum[b] += d;
            ++count[b];
            ++out.pairs;
        }
    }
    if (out.pairs == 0) return out;
    double d_prev = 0, c_prev = 1;
    const double target = std::exp(-1.0);
    for (std::size_t b = 1; b < count.size(); ++b) {
        if (count[b] == 0) continue;
        const double d = dist_sum[b] / static_cast<double>(count[b]), c = corr_sum[b] / static_cast<double>(count[b]);
        if (c < target) {
            out.reached = true;
            out.length = c > 0 ? d_prev + (d - d_prev) * (std::log(c_prev) + 1.0) / (std::log(c_prev) - std::log(c))
                               : d_prev + (d - d_prev) * (c_prev - target) / (c_prev - c);
            return out;
        }
        d_prev = d, c_prev = c;
    }
    out.length = d_prev;  // never below 1/e: a lower bound
    return out;
}

}  // namespace stalk
