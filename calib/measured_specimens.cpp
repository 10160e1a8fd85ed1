// The mean of single-specimen curves. See calib/measured_specimens.h.
#include "calib/measured_specimens.h"

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "calib/scatter_correlation.h"

namespace stalk {

SpecimenError::SpecimenError(int i, const std::string& r)
    : std::invalid_argument(i < 0 ? r : "specimen " + std::to_string(i) + ": " + r), index(i), rule(r) {}

namespace {

struct Branch {
    std::vector<double> x, y;  // abscissa increasing (the unloading branch reversed)
};

// a specimen's points of one branch, in increasing x; checks the branch's own order
Branch branch_of(const MeasuredCurve& c, int which, int index) {
    Branch b;
    for (std::size_t i = 0; i < c.x.size(); ++i) {
        const int bi = c.branch.empty() ? 0 : c.branch[i];
        if (bi != which) continue;
        if (!b.x.empty()) {
            const double prev = b.x.back();
            if (which == 0 && !(c.x[i] > prev))
                throw SpecimenError(index, "loading abscissa not strictly increasing at point " + std::to_string(i));
            if (which == 1 && !(c.x[i] < prev))
                throw SpecimenError(index, "unloading abscissa not strictly decreasing at point " + std::to_string(i));
        }
        b.x.push_back(c.x[i]);
        b.y.push_back(c.y[i]);
    }
    if (which == 1) {
        std::reverse(b.x.begin(), b.x.end());
        std::reverse(b.y.begin(), b.y.end());
    }
    return b;
}

double interpolate(const Branch& b, double x) {
    if (x <= b.x.front()) return b.y.front();
    const auto it = std::lower_bound(b.x.begin(), b.x.end(), x);
    if (it == b.x.end()) return b.y.back();  // x equals the last point up to rounding
    const std::size_t j = static_cast<std::size_t>(it - b.x.begin());
    if (*it == x) return b.y[j];  // (j >= 1: x lies above the first point)
    const double t = (x - b.x[j - 1]) / (b.x[j] - b.x[j - 1]);
    return b.y[j - 1] + t * (b.y[j] - b.y[j - 1]);
}

}  // namespace

MeasuredCurve mean_of_specimens(const std::vector<MeasuredCurve>& specimens, double grid_step, int sd_window) {
    const std::size_t n = specimens.size();
    if (n < 2) throw SpecimenError(-1, "at least 2 specimen curves are needed for a spread (got " + std::to_string(n) + ")");
    if (!(grid_step >= 0) || !std::isfinite(grid_step)) throw SpecimenError(-1, "grid step must be >= 0 and finite");
    if (sd_window < 0) throw SpecimenError(-1, "sd window must be >= 0 grid points (got " + std::to_string(sd_window) + ")");
    const MeasuredCurve& first = specimens.front();
    bool unloading = false;
    for (std::size_t k = 0; k < n; ++k) {
        const MeasuredCurve& c = specimens[k];
        if (c.test != first.test) throw SpecimenError(static_cast<int>(k), "test '" + c.test + "' differs from the first specimen's '" + first.test + "'");
        if (c.x_unit != first.x_unit)
            throw SpecimenError(static_cast<int>(k), "abscissa unit '" + c.x_unit + "' differs from the first specimen's '" + first.x_unit +
                                                         "' (all in lengths or all in ratios)");
        const bool has = std::find(c.branch.begin(), c.branch.end(), 1) != c.branch.end();
        if (k == 0) unloading = has;
        else if (has != unloading)
            throw SpecimenError(static_cast<int>(k), std::string(has ? "has" : "has no") + " unloading branch, the first specimen " +
                                                         (unloading ? "has one" : "has none") + " (all or none must)");
    }
    MeasuredCurve out;
    out.test = first.test;
    out.x_quantity = first.x_quantity;
    out.y_quantity = first.y_quantity;
    out.x_unit = first.x_unit;
    out.y_unit = first.y_unit;
    out.n_specimens = static_cast<int>(n);
    std::vector<std::vector<double>> per(n);  // [specimen][grid point]
    double step_used = 0;
    for (int which = 0; which <= (unloading ? 1 : 0); ++which) {
        std::vector<Branch> bs;
        double lo = -INFINITY, hi = INFINITY;
        for (std::size_t k = 0; k < n; ++k) {
            bs.push_back(branch_of(specimens[k], which, static_cast<int>(k)));
            if (bs.back().x.size() < 2)
                throw SpecimenError(static_cast<int>(k), std::string("fewer than 2 ") + (which == 0 ? "loading" : "unloading") + " points");
            lo = std::max(lo, bs.back().x.front());
            hi = std::min(hi, bs.back().x.back());
        }
        const char* name = which == 0 ? "loading" : "unloading";
        if (!(hi > lo)) throw SpecimenError(-1, std::string("the specimens' ") + name + " ranges do not overlap");
        const double step = grid_step > 0 ? grid_step : (hi - lo) / 200.0;
        if (!(step < hi - lo))
            throw SpecimenError(-1, "grid step " + std::to_string(step) + " is not smaller than the specimens' common " + name +
                                        " range " + std::to_string(hi - lo) + " [" + first.x_unit + "]");
        step_used = step;
        const std::size_t m = static_cast<std::size_t>(std::floor((hi - lo) / step * (1 + 1e-12))) + 1;
        for (std::size_t i = 0; i < m; ++i) {
            // loading from lo upwards, unloading from hi (the turning point) downwards
            const double x = which == 0 ? std::min(hi, lo + static_cast<double>(i) * step) : std::max(lo, hi - static_cast<double>(i) * step);
            out.x.push_back(x);
            if (unloading) out.branch.push_back(which);
            for (std::size_t k = 0; k < n; ++k) per[k].push_back(interpolate(bs[k], x));
        }
    }
    const std::size_t m = out.x.size();
    const double nd = static_cast<double>(n);
    out.y.assign(m, 0.0);
    std::vector<double> var(m, 0.0), sd(m, 0.0);
    for (std::size_t i = 0; i < m; ++i) {
        for (std::size_t k = 0; k < n; ++k) out.y[i] += per[k][i] / nd;
        for (std::size_t k = 0; k < n; ++k) var[i] += (per[k][i] - out.y[i]) * (per[k][i] - out.y[i]) / (nd - 1);
        sd[i] = std::sqrt(var[i]);
    }
    // the variance pooled over the window, within the point's branch
    const auto branch_at = [&](std::size_t i) { return out.branch.empty() ? 0 : out.branch[i]; };
    out.y_sd.assign(m, 0.0);
    const std::size_t w = static_cast<std::size_t>(sd_window);
    for (std::size_t i = 0; i < m; ++i) {
        double s = 0;
        std::size_t used = 0;
        for (std::size_t j = i >= w ? i - w : 0; j <= std::min(m - 1, i + w); ++j)
            if (branch_at(j) == branch_at(i)) s += var[j], ++used;
        out.y_sd[i] = std::sqrt(s / static_cast<double>(used));
    }
    // the correlation of the deviations is normalised by the pointwise sds (a correlation stays within [-1, 1])
    const CorrelationLength l = correlation_length(out.x, out.branch, per, out.y, sd);
    out.sd_correlation_length = std::isfinite(l.length) ? l.length : 0.0;
    nlohmann::json files = nlohmann::json::array();
    for (const MeasuredCurve& c : specimens) files.push_back(c.source_file);
    out.specimens = specimens;
    out.metadata["specimens"] = {{"count", n},
                                 {"files", files},
                                 {"grid_step", step_used},
                                 {"sd_window", sd_window},
                                 {"sd_pointwise", sd},
                                 {"sd_correlation_length_estimate",
                                  {{"value", std::isfinite(l.length) ? nlohmann::json(l.length) : nlohmann::json(nullptr)},
                                   {"reached", l.reached},
                                   {"pairs", l.pairs}}}};
    return out;
}

bool states_correlation_length(const MeasuredCurve& curve) {
    const nlohmann::json& m = curve.metadata;
    return m.is_object() && m.contains("set_entry") && m["set_entry"].is_object() && m["set_entry"].contains("sd_correlation_length");
}

std::vector<std::vector<double>> specimens_on(const MeasuredCurve& curve) {
    std::vector<std::vector<double>> out;
    for (std::size_t k = 0; k < curve.specimens.size(); ++k) {
        const Branch loading = branch_of(curve.specimens[k], 0, static_cast<int>(k));
        const Branch unloading = branch_of(curve.specimens[k], 1, static_cast<int>(k));
        std::vector<double> v;
        for (std::size_t i = 0; i < curve.x.size(); ++i) {
            const bool un = !curve.branch.empty() && curve.branch[i] == 1 && !unloading.x.empty();
            const Branch& b = un ? unloading : loading;
            if (b.x.empty()) throw SpecimenError(static_cast<int>(k), "no loading points to interpolate");
            v.push_back(interpolate(b, curve.x[i]));
        }
        out.push_back(std::move(v));
    }
    return out;
}

}  // namespace stalk
