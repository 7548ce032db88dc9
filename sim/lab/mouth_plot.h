// `meshtalk-lab animate --mouth PLOT.svg`: the mouth's opening against the sound, as an SVG plot
// (no plotting library) and a CSV beside it (issue 7: real speech, where there is no ground
// truth to measure a lip error against). The measures are mt::metrics' (metrics.h).
#pragma once

#include <span>
#include <string>

#include "mt/core/error.h"
#include "mt/inference/metrics.h"

namespace mt::cli {

// Writes the plot: mouth opening (mm, left axis) and loudness (dB FS, right axis) over time
// (1/fps per value), titled `title`. kIoError naming the file.
Status write_mouth_plot(const std::string& path, const std::string& title,
                        std::span<const double> opening_mm, std::span<const double> loudness_db,
                        int fps);

// frame,time_s,mouth_mm,loudness_db, one line per frame.
Status write_mouth_csv(const std::string& path, std::span<const double> opening_mm,
                       std::span<const double> loudness_db, int fps);

// `meshtalk-lab eval-real --plot`: the smallest inner-lip gap (mm) per frame (1/fps each) with the
// aligned phones marked along the time axis: a label per phone, /p b m/ shaded in red, and
// the closure threshold `closed_mm` as a dashed line. kIoError naming the file.
Status write_phone_gap_plot(const std::string& path, const std::string& title,
                            std::span<const double> gap_mm, int fps,
                            std::span<const inference::PhoneSpan> phones, double closed_mm);

}  // namespace mt::cli
