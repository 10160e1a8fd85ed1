#include "calib/convergence.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace stalk {

namespace {

double rms_diff(const std::vector<double>& a, const std::vector<double>& b, std::size_t n) {
    if (n == 0) return 0.0;
    double s = 0;
    for (std::size_t k = 0; k < n; ++k) s += (a[k] - b[k]) * (a[k] - b[k]);
    return std::sqrt(s / static_cast<double>(n));
}

double mean_of(const std::vector<TestRun>& runs, double TestRun::*field) {
    double s = 0;
    for (const TestRun& r : runs) s += r.*field;
    return runs.empty() ? 0.0 : s / static_cast<double>(runs.size());
}

/// Largest kinetic/elastic ratio over the loading samples up to the peak force (force > 5 % of it).
double kinetic_before_peak(const TestRun& r) {
    double k = 0;
    for (const CurveSample& c : r.curve) {
        if (c.branch != 0) break;
        if (c.force > 0.05 * r.peak_force) k = std::max(k, c.kinetic_ratio);
        if (c.x >= r.peak_x) break;
    }
    return k;
}

void fill_common(ConvergenceRow& r, const std::vector<TestRun>& a, const std::vector<TestRun>& b) {
    r.seeds = a.size();
    for (const TestRun& x : a) r.kinetic_ratio = std::max(r.kinetic_ratio, x.max_kinetic_ratio);
    for (const TestRun& x : b) r.kinetic_ratio_half = std::max(r.kinetic_ratio_half, x.max_kinetic_ratio);
    for (const TestRun& x : a) r.kinetic_prepeak = std::max(r.kinetic_prepeak, kinetic_before_peak(x));
    for (const TestRun& x : b) r.kinetic_prepeak_half = std::max(r.kinetic_prepeak_half, kinetic_before_peak(x));
    r.seconds = mean_of(a, &TestRun::wall_seconds);
    r.seconds_half = mean_of(b, &TestRun::wall_seconds);
}

/// a: runs at the setting, b: runs at the halved setting (same seeds, same order).
ConvergenceRow compare_curves_of(const std::string& test, double par, double par_half, const std::vector<TestRun>& a,
                                 const std::vector<TestRun>& b) {
    ConvergenceRow r;
    r.test = test;
    r.parameter = par;
    r.parameter_half = par_half;
    fill_common(r, a, b);
    r.peak = mean_of(a, &TestRun::peak_force);
    r.peak_half = mean_of(b, &TestRun::peak_force);
    r.change_peak = r.peak_half > 0 ? std::abs(r.peak - r.peak_half) / r.peak_half : 0.0;
    // single seed: the first one, on its slower run's samples
    const Curve slow0 = to_curve(b.front());
    const std::vector<double> fast0 = resample(to_curve(a.front()), slow0);
    r.change_single = b.front().peak_force > 0 ? rms_diff(fast0, slow0.force, fast0.size()) / b.front().peak_force : 0.0;
    // seed means on the first seed's slower grid
    std::vector<Curve> ca, cb;
    for (const TestRun& x : a) ca.push_back(to_curve(x));
    for (const TestRun& x : b) cb.push_back(to_curve(x));
    const std::vector<double> ma = mean_on_grid(ca, slow0), mb = mean_on_grid(cb, slow0);
    double peak = 0;
    std::size_t k_peak = 0;
    for (std::size_t k = 0; k < mb.size(); ++k)
        if ((slow0.branch.empty() || slow0.branch[k] == 0) && mb[k] > peak) peak = mb[k], k_peak = k;
    if (peak > 0) {
        r.change_mean = rms_diff(ma, mb, mb.size()) / peak;
        r.change_prepeak = rms_diff(ma, mb, k_peak + 1) / peak;
        double s2 = 0;
        for (const Curve& c : cb) {
            const std::vector<double> f = resample(c, slow0);
            for (std::size_t k = 0; k < f.size(); ++k) s2 += (f[k] - mb[k]) * (f[k] - mb[k]);
        }
        r.scatter = mb.empty() ? 0.0 : std::sqrt(s2 / static_cast<double>(mb.size() * cb.size())) / peak;
        const std::size_t n = ca.size();
        if (n > 1) {
            std::vector<std::vector<double>> d;  // per seed: fast - slow on the grid
            for (std::size_t s = 0; s < n; ++s) {
                const std::vector<double> fa = resample(ca[s], slow0), fb = resample(cb[s], slow0);
                std::vector<double> ds(fa.size());
                for (std::size_t k = 0; k < fa.size(); ++k) ds[k] = fa[k] - fb[k];
                d.push_back(ds);
            }
            double v = 0;
            for (std::size_t k = 0; k < mb.size(); ++k) {
                const double dm = ma[k] - mb[k];
                double q = 0;
                for (std::size_t s = 0; s < n; ++s) q += (d[s][k] - dm) * (d[s][k] - dm);
                v += q / static_cast<double>(n - 1) / static_cast<double>(n);
            }
            r.se = mb.empty() ? 0.0 : std::sqrt(v / static_cast<double>(mb.size())) / peak;
        }
    }
    return r;
}

void require_complete(const ModelRuns& m) {
    if (!m.failure.empty()) throw SimulationBlowUp(m.failure);
}

}  // namespace

std::vector<ConvergenceRow> speed_convergence(const LabSetup& lab, const MaterialSpec& mat,
                                              const std::vector<std::uint64_t>& seeds, bool bending, bool compression,
                                              bool cutting) {
    if (seeds.empty()) throw std::invalid_argument("convergence: at least one seed is needed");
    std::vector<ConvergenceRow> rows;
    if (bending || compression) {
        LabSetup half = lab;
        half.bending.speed *= 0.5;
        half.compression.speed *= 0.5;
        const ModelRuns a = run_model(lab, mat, seeds, bending, compression, false);
        require_complete(a);
        const ModelRuns b = run_model(half, mat, seeds, bending, compression, false);
        require_complete(b);
        if (bending)
            rows.push_back(compare_curves_of("bending", lab.bending.speed, half.bending.speed, a.bending, b.bending));
        if (compression)
            rows.push_back(compare_curves_of("compression", lab.compression.speed, half.compression.speed, a.compression,
                                             b.compression));
    }
    if (cutting) {
        LabSetup fine = lab;
        fine.cutting.time_step_fraction *= 0.5;
        const ModelRuns a = run_model(lab, mat, seeds, false, false, true);
        require_complete(a);
        const ModelRuns b = run_model(fine, mat, seeds, false, false, true);
        require_complete(b);
        ConvergenceRow r;
        r.test = "cutting";
        r.parameter = lab.cutting.time_step_fraction;
        r.parameter_half = fine.cutting.time_step_fraction;
        fill_common(r, a.cutting, b.cutting);
        r.kinetic_prepeak = r.kinetic_ratio;
        r.kinetic_prepeak_half = r.kinetic_ratio_half;
        r.peak = mean_of(a.cutting, &TestRun::cutting_work);
        r.peak_half = mean_of(b.cutting, &TestRun::cutting_work);
        const double w0 = a.cutting.front().cutting_work, w0h = b.cutting.front().cutting_work;
        r.change_single = w0h != 0 ? std::abs(w0 - w0h) / std::abs(w0h) : 0.0;
        r.change_mean = r.change_prepeak = r.change_peak =
            r.peak_half != 0 ? std::abs(r.peak - r.peak_half) / std::abs(r.peak_half) : 0.0;
        double s2 = 0;
        for (const TestRun& x : b.cutting) s2 += (x.cutting_work - r.peak_half) * (x.cutting_work - r.peak_half);
        const std::size_t n = b.cutting.size();
        r.scatter = n > 1 && r.peak_half != 0 ? std::sqrt(s2 / static_cast<double>(n - 1)) / std::abs(r.peak_half) : 0.0;
        if (n > 1 && r.peak_half != 0) {
            const double dm = r.peak - r.peak_half;
            double q = 0;
            for (std::size_t s = 0; s < n; ++s) {
                const double ds = a.cutting[s].cutting_work - b.cutting[s].cutting_work;
                q += (ds - dm) * (ds - dm);
            }
            r.se = std::sqrt(q / static_cast<double>(n - 1) / static_cast<double>(n)) / std::abs(r.peak_half);
        }
        rows.push_back(r);
    }
    return rows;
}

std::string convergence_markdown(const std::vector<ConvergenceRow>& rows) {
    std::ostringstream os;
    auto pct = [&](double v) {
        std::ostringstream s;
        s.setf(std::ios::fixed);
        s.precision(v < 0.1 ? 2 : 1);
        s << 100 * v << " %";
        return s.str();
    };
    os.precision(4);
    os << "| test | setting | halved | seeds | change: single seed | seed mean | ± se | pre-peak | peak/work | seed scatter "
          "| peak [N] / work [J] | halved | max KE ratio: to peak | halved | whole loading | halved | wall [s] | halved |\n";
    os << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const ConvergenceRow& r : rows) {
        const std::string unit = r.test == "cutting" ? " (dt fraction)" : " m/s";
        os << "| " << r.test << " | " << r.parameter << unit << " | " << r.parameter_half << " | " << r.seeds << " | "
           << pct(r.change_single) << " | " << pct(r.change_mean) << " | " << pct(r.se) << " | " << pct(r.change_prepeak) << " | "
           << pct(r.change_peak) << " | " << pct(r.scatter) << " | " << r.peak << " | " << r.peak_half << " | "
           << r.kinetic_prepeak << " | " << r.kinetic_prepeak_half << " | " << r.kinetic_ratio << " | " << r.kinetic_ratio_half << " | " << r.seconds << " | " << r.seconds_half << " |\n";
    }
    return os.str();
}

}  // namespace stalk
