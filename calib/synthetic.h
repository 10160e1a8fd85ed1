// Synthetic measured sets made by the toolkit (issue 6 proofs, examples): the model at known
// parameters, optionally with hidden library effects, run on specimen seeds the calibration never
// uses, with measurement noise added. The files written say nothing about the effects; the truth is
// returned separately (synthetic_truth) for the caller to keep elsewhere.
//
// Curves: y_k = mean over the n_d specimen seeds of the simulated force on the grid + e_k,
// e_k ~ N(0, (noise * peak |mean|)^2) independent (GSL mt19937 seeded with noise_seed); the stated
// sd is sqrt(s_k^2 + n_d (noise * peak)^2) with s_k the pointwise sample sd over the specimens, so
// that sd/sqrt(n) is the exact standard error of the stated mean. Cutting: the same with the mean
// work. n_specimens = n_d.
#pragma once

#include "calib/calibration.h"
#include "calib/measured_data.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace stalk {

struct SyntheticSpec {
    std::vector<double> params{60e6, 40e6, 20e6};  ///< S_C, S_T, S_S [, E] [Pa]
    double cov = 0.4;                              ///< CoV of the strengths [-]
    std::vector<std::pair<std::string, double>> effects;  ///< hidden effects (name, gamma)
    std::vector<std::uint64_t> seeds{101, 102, 103, 104, 105};  ///< the specimens
    double noise = 0.01;               ///< measurement noise sd, fraction of the peak (curves) / of the work [-]
    std::uint64_t noise_seed = 1;
    double bending_travel = 0.006;     ///< [m]
    double bending_dx = 2e-4;          ///< grid spacing [m]
    double compression_deflection = 0.4;  ///< [fraction of D]
    double compression_dx = 0.02;      ///< [fraction of D]
    bool bending = true, compression = true, cutting = true;
    std::string name = "synthetic";
    /// Write one curve per specimen instead of their mean: specimen j's curve is its simulated force on
    /// the grid plus its own noise N(0, n_d (noise * peak)^2) per point, so that the mean of the n_d
    /// specimens carries the noise sd noise * peak of the default mode; the set's curve is then their
    /// mean_of_specimens on the grid (sd across the specimens, estimated correlation length). Default: false.
    bool specimen_curves = false;
};
void validate(const SyntheticSpec& s);

/// The measured set (loading branches only).
MeasuredSet make_synthetic_set(const LabSetup& lab, const SyntheticSpec& s);
/// Everything that made it (for a file kept apart from the data).
nlohmann::json synthetic_truth(const SyntheticSpec& s);
/// Write set.json and the curve CSVs of `m` into `dir` (created; files written atomically).
void write_measured_set(const std::filesystem::path& dir, const MeasuredSet& m, const std::string& description,
                        const std::string& provenance);

}  // namespace stalk
