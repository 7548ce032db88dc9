// `meshtalk animate --mouth PLOT.svg`: the mouth's opening against the sound, as an SVG plot
// (no plotting library) and a CSV beside it (issue 7: real speech, where there is no ground
// truth to measure a lip error against). The measures are mt::metrics' (metrics.h).
#pragma once

#include <span>
#include <string>

#include "mt/core/error.h"

namespace mt::cli {

// Writes the plot: mouth opening (mm, left axis) and loudness (dB FS, right axis) over time
// (1/fps per value), titled `title`. kIoError naming the file.
Status write_mouth_plot(const std::string& path, const std::string& title,
                        std::span<const double> opening_mm, std::span<const double> loudness_db,
                        int fps);

// frame,time_s,mouth_mm,loudness_db, one line per frame.
Status write_mouth_csv(const std::string& path, std::span<const double> opening_mm,
                       std::span<const double> loudness_db, int fps);

}  // namespace mt::cli
