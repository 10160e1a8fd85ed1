// Study configuration: everything a run of the virtual laboratory needs, read from one JSON file.
//
// The JSON is the user-facing form: SI values with unit-suffixed keys ("span_m", "speed_m_per_s",
// "youngs_modulus_Pa"); apps/default_config.json is to_json(StudyConfig{}) and documents every key.
// A key that is absent takes its default; an unknown key is an error (typos are caught). Values are
// checked once here, at the boundary, with the core validate() functions; every error names the
// file, the JSON path, the rule and the value:
//   config.json: /tests/bending/span_m must be > 0 and finite (got -0.1)
#pragma once

#include "calib/calibration.h"
#include "calib/diagnose.h"
#include "core/lab.h"
#include "core/specimen.h"

#include <nlohmann/json.hpp>

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace stalk {

struct StudyConfig {
    SpecimenSpec specimen;
    MaterialSpec material;
    BendingProtocol bending;
    CompressionProtocol compression;
    CuttingProtocol cutting;
    RunOptions run;  ///< only run.simulation is configured from JSON (time step, damping, skin, runaway)
    std::uint64_t seed = 1;
    std::string measurements = "measurements/cornstalk";  ///< measured set directory (calibration target)
    CalibrationOptions calibration;  ///< seeds, weights, bounds, NLopt stages (cov/progress/stop set per run)
    std::vector<double> covs{0.0, 0.2, 0.4, 0.6, 0.8, 1.0};  ///< CoVs of the study [-], each in [0, 1]
    DiagnoseOptions diagnosis;       ///< the residual loop (diagnose command)
    nlohmann::json raw;  ///< the JSON as read (null for defaults); not written by to_json
};

/// Bad configuration. what() = "<file>: <path> <rule>" (path is a JSON pointer such as
/// "/tests/bending/span_m"; "<file>: <rule>" when the problem concerns the whole file).
class ConfigError : public std::runtime_error {
   public:
    ConfigError(std::string file, std::string path, std::string rule);
    std::string file;  ///< the file as given ("" is shown as "<defaults>")
    std::string path;  ///< JSON pointer, may be empty
    std::string rule;  ///< "must be > 0 and finite (got -0.1)", "is not a known key ...", or a sentence
                       ///< starting with ": " for a whole section ("/specimen: at least one of ...")
};

/// The virtual laboratory of a configuration (specimen, material, protocols, run options).
LabSetup lab_setup(const StudyConfig& c);

/// Read and validate a configuration file. An empty path gives the defaults (validated). A path
/// that does not exist, invalid JSON, an unknown key, a wrong type or an invalid value throw
/// ConfigError. Absent keys keep their defaults.
StudyConfig load_config(const std::filesystem::path& file);

/// Parse and validate a JSON document; `file` only labels the error messages.
StudyConfig config_from_json(const nlohmann::json& j, const std::string& file);

/// The full configuration, defaults filled in (for recording in results). Every field SI,
/// strength CoVs as the three cov_* keys. config_from_json(to_json(c)) reproduces c exactly.
nlohmann::json to_json(const StudyConfig& c);

/// Run the core validate() functions on `c` and turn their messages into ConfigErrors naming the
/// JSON path (see core_field_to_json_path). Called by load_config and config_from_json.
void validate_config(const StudyConfig& c, const std::string& file);

/// Convert a core std::invalid_argument message ("tests.bending.span must be > 0 ...") into a
/// ConfigError for `file`, mapping the core field name to its JSON path. The laboratory throws a few
/// checks only at run time (e.g. "tests.bending.span must be < the specimen length"); callers of
/// run_bending & co. use this to report them the same way. `c` tells which strength key was given
/// ("cov" shorthand or the individual cov_*). Messages that name no known field keep their text.
ConfigError config_error_from_core(const std::string& file, const std::string& core_message, const StudyConfig& c);

/// JSON pointer of a core field name ("tests.bending.span" -> "/tests/bending/span_m"), "" if unknown.
std::string core_field_to_json_path(const std::string& core_field);

/// The whole table (core field name, JSON pointer), e.g. for checking that every pointer exists.
const std::vector<std::pair<std::string, std::string>>& core_field_table();

}  // namespace stalk
