// Small column table for time series output (CSV with '#' comment lines).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace stalk {

struct CsvTable {
    /// Header names including the unit, e.g. "time [s]".
    std::vector<std::string> columns;
    std::vector<std::vector<double>> rows;

    void add_row(std::vector<double> row) { rows.push_back(std::move(row)); }
};

/// Write the table atomically: '#'-prefixed comment lines first, then the header line, then
/// one line per row with values printed "%.10g". Throws std::runtime_error if a row length
/// differs from the number of columns (nothing is written then) or on I/O error.
/// Column names must not contain ',', '"' or a newline.
void write_csv(const std::filesystem::path& file, const CsvTable& table,
               const std::vector<std::string>& comment_lines = {});

/// The cells of one CSV line (no quoting; a trailing comma gives an empty last cell).
std::vector<std::string> split_commas(const std::string& line);

/// Read a file written by write_csv (lines starting with '#' and blank lines are skipped;
/// the first remaining line is the header). Throws std::runtime_error on malformed input.
CsvTable read_csv(const std::filesystem::path& file);

}  // namespace stalk
