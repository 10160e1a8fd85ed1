// Convergence study of the loading protocols: is the configured loading slow enough (and damped
// enough) to be quasi-static? Each press test (bending, compression) is run at its speed and at half
// of it; the cutting test is a dynamic pendulum impact at a physical knife speed, so there its time
// step (tests.cutting.time_step_fraction) is halved instead. Every run uses the same seeds at both settings (common random numbers).
//
// Two measures of the change are reported, because brittle bond failure makes a single curve after
// its peak chaotic: which of several nearly equally loaded bonds breaks first decides the rest of the
// curve, and any perturbation (a different speed, time step, even round-off) can flip that choice.
//   single   the RMS difference of one seed's two curves over the whole curve (loading and
//            unloading) on the slower run's samples, relative to the slower run's peak force
//            (the study's original measure; at CoV 0 every seed is the same specimen).
//   mean     the same RMS difference between the seed-mean curves (the curves the calibration fits
//            and the ensemble reports), relative to the slower mean curve's peak.
//   prepeak  the RMS difference of the seed-mean curves over the loading branch up to the slower
//            mean curve's peak (where the response is not chaotic), relative to that peak.
//   peak     relative change of the mean peak force (cutting: of the mean cutting work).
//   scatter  the seed-to-seed scatter of single curves about their mean (RMS, relative to the peak;
//            cutting: sd/mean of the work): the size of a difference that chaos alone produces.
//   se       standard error of the seed-mean change: the per-seed differences (same seed at both
//            settings) have a sample sd s(x) at each abscissa; se = RMS over x of s(x)/sqrt(n),
//            relative to the peak (cutting: of the work). A mean change well below 2 se is not
//            resolved by the seeds used; 0 with one seed.
#pragma once

#include "calib/calibration.h"

#include <cstdint>
#include <string>
#include <vector>

namespace stalk {

struct ConvergenceRow {
    std::string test;
    double parameter = 0;        ///< speed [m/s] (bending, compression) or time-step fraction (cutting)
    double parameter_half = 0;   ///< the halved value
    std::size_t seeds = 0;       ///< number of seeds
    double change_single = 0;    ///< first seed, whole curve (cutting: |dW|/W of the first seed) [-]
    double change_mean = 0;      ///< seed-mean curves, whole curve (cutting: |dW_mean|/W_mean) [-]
    double change_prepeak = 0;   ///< seed-mean curves, loading branch up to the peak (cutting: = change_mean) [-]
    double change_peak = 0;      ///< mean peak force (cutting: mean work) [-]
    double scatter = 0;          ///< seed scatter of single curves (cutting: sd/mean of the work), slower run [-]
    double se = 0;               ///< standard error of change_mean from the paired per-seed differences [-]
    double peak = 0, peak_half = 0;                    ///< mean peak force [N] (press tests) or mean cutting work [J]
    double kinetic_ratio = 0, kinetic_ratio_half = 0;  ///< largest max kinetic/elastic ratio over the seeds
    /// the same over the loading samples up to each run's peak force (before the brittle failure;
    /// cutting: = kinetic_ratio)
    double kinetic_prepeak = 0, kinetic_prepeak_half = 0;
    double seconds = 0, seconds_half = 0;              ///< mean wall time of one run [s]
};

/// Run the study at the lab's settings with `mat` (its strength CoVs) and `seeds`.
std::vector<ConvergenceRow> speed_convergence(const LabSetup& lab, const MaterialSpec& mat,
                                              const std::vector<std::uint64_t>& seeds, bool bending = true,
                                              bool compression = true, bool cutting = true);

std::string convergence_markdown(const std::vector<ConvergenceRow>& rows);

}  // namespace stalk
