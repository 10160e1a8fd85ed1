// A small virtual laboratory (a 40 mm internode, short strokes) that CI can calibrate in about a
// minute, and synthetic measurements made by the toolkit at known parameters.
#pragma once

#include "calib/calibration.h"

namespace stalk::testing {

inline LabSetup small_lab() {
    LabSetup lab;
    lab.specimen.length = 0.040;
    lab.specimen.mass = 32.9e-3 * 0.040 / 0.1239;
    lab.bending.span = 0.030;
    lab.bending.speed = 1.0;
    lab.bending.sample_every = 2e-4;
    lab.compression.speed = 1.0;
    lab.compression.sample_every = 0.02;
    lab.cutting.support_span = 0.030;
    // The recovery test's valley was measured with the cut at 0.3 of the critical step; the default
    // is now 0.15 (convergence study), under which S_C drifts to +67 % along the valley at J = 0.03.
    // This fixture tests the calibration pipeline, not the cut's time-step convergence.
    lab.cutting.time_step_fraction = 0.3;
    // Likewise the bending step: these fixtures were tuned with the press tests at 0.3 of the estimate
    // without local damping (the bending default became 0.45 of it with the slower anvil of session 5;
    // at 0.45 the two-effect diagnosis on this small lab found compliance but not the pith, see the
    // README); since session 17 the estimate takes the local damping 0.7 in, and 0.39 of it is that step.
    lab.bending.time_step_fraction = 0.39;
    return lab;
}

/// Measurements made by the model at `truth` (S_C, S_T, S_S [Pa]) and `cov` with `seeds`: the
/// seed-mean curves on the simulated grid and the mean cutting work with sd `work_sd_fraction` of it.
inline MeasuredSet synthetic_measurements(const LabSetup& lab_in, const std::vector<double>& truth, double cov,
                                          const std::vector<std::uint64_t>& seeds, double bending_travel = 0.006,
                                          double compression_deflection = 0.4, double work_sd_fraction = 0.1) {
    LabSetup lab = lab_in;
    lab.bending.end_displacement = bending_travel;
    lab.bending.unload = false;
    lab.compression.end_deflection = compression_deflection;
    lab.compression.unload = false;
    const ModelRuns runs = run_model(lab, material_at(lab, truth, cov), seeds, true, true, true);
    MeasuredSet m;
    m.name = "synthetic";
    m.specimen.diameter_m = lab.specimen.diameter;
    m.specimen.length_m = lab.specimen.length;
    m.specimen.mass_kg = lab.specimen.mass;
    auto make = [&](const std::vector<TestRun>& rs, const std::string& test, double x_end, double dx) {
        MeasuredCurve c;
        c.test = test;
        c.x_unit = test == "compression" ? "1" : "m";
        Curve grid;
        for (double x = dx; x <= x_end * (1 + 1e-9); x += dx) grid.x.push_back(x);
        grid.force.assign(grid.x.size(), 0.0);
        std::vector<Curve> sims;
        for (const TestRun& r : rs) sims.push_back(to_curve(r));
        c.x = grid.x;
        c.y = mean_on_grid(sims, grid);
        return c;
    };
    m.bending = make(runs.bending, "bending", bending_travel, 2e-4);
    m.compression = make(runs.compression, "compression", compression_deflection, 0.02);
    double w = 0;
    for (const TestRun& r : runs.cutting) w += r.cutting_work;
    w /= static_cast<double>(runs.cutting.size());
    m.cutting_work = MeasuredScalar{"cutting", "cutting_work", "J", w, work_sd_fraction * w, 10};
    return m;
}

}  // namespace stalk::testing
