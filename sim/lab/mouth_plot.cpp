#include "mouth_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "mt/core/posix.h"

namespace mt::cli {
namespace {

constexpr double kWidth = 960, kHeight = 320, kLeft = 60, kRight = 60, kTop = 36, kBottom = 44;

std::string escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else if (c == '"')
      o += "&quot;";
    else
      o += c;
  }
  return o;
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", v);
  return b;
}

// A nice step for about `n` ticks over [lo, hi].
double tick_step(double lo, double hi, int n) {
  const double raw = (hi - lo) / n;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * p >= raw) return m * p;
  return 10 * p;
}

}  // namespace

Status write_mouth_plot(const std::string& path, const std::string& title,
                        std::span<const double> opening, std::span<const double> loudness,
                        int fps) {
  const size_t n = std::min(opening.size(), loudness.size());
  if (n == 0) return Error(Errc::kInvalidArgument, path + ": no frame to plot");
  const double seconds = static_cast<double>(n) / fps;
  const double open_top = std::max(1.0, *std::max_element(opening.begin(), opening.begin() + n));
  const double db_top = 0.0, db_bottom = -80.0;
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom;
  const auto x_of = [&](double t) { return kLeft + pw * t / std::max(seconds, 1e-9); };
  const auto y_open = [&](double v) { return kTop + ph * (1.0 - v / (open_top * 1.05)); };
  const auto y_db = [&](double v) {
    return kTop + ph * (db_top - std::clamp(v, db_bottom, db_top)) / (db_top - db_bottom);
  };
  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kWidth << "\" height=\""
    << kHeight << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << kLeft << "\" y=\"20\" font-size=\"14\">" << escape(title) << "</text>\n";
  // Axes, grid and labels.
  o << "<g stroke=\"#ccc\" stroke-width=\"1\">\n";
  const double ts = tick_step(0, seconds, 10);
  for (double t = 0; t <= seconds + 1e-9; t += ts)
    o << "<line x1=\"" << num(x_of(t)) << "\" y1=\"" << kTop << "\" x2=\"" << num(x_of(t))
      << "\" y2=\"" << kTop + ph << "\"/>\n";
  o << "</g>\n<g fill=\"#333\">\n";
  for (double t = 0; t <= seconds + 1e-9; t += ts)
    o << "<text x=\"" << num(x_of(t)) << "\" y=\"" << kTop + ph + 16
      << "\" text-anchor=\"middle\">" << num(t) << "</text>\n";
  o << "<text x=\"" << kLeft + pw / 2 << "\" y=\"" << kHeight - 8
    << "\" text-anchor=\"middle\">time (s)</text>\n";
  const double os = tick_step(0, open_top, 5);
  for (double v = 0; v <= open_top * 1.05; v += os)
    o << "<text x=\"" << kLeft - 6 << "\" y=\"" << num(y_open(v) + 4)
      << "\" text-anchor=\"end\" fill=\"#c00\">" << num(v) << "</text>\n";
  for (double v = db_bottom; v <= db_top; v += 20)
    o << "<text x=\"" << kLeft + pw + 6 << "\" y=\"" << num(y_db(v) + 4) << "\" fill=\"#777\">"
      << num(v) << "</text>\n";
  o << "<text x=\"14\" y=\"" << kTop + ph / 2 << "\" fill=\"#c00\" transform=\"rotate(-90 14 "
    << kTop + ph / 2 << ")\" text-anchor=\"middle\">mouth opening (mm)</text>\n"
    << "<text x=\"" << kWidth - 10 << "\" y=\"" << kTop + ph / 2
    << "\" fill=\"#777\" transform=\"rotate(90 " << kWidth - 10 << " " << kTop + ph / 2
    << ")\" text-anchor=\"middle\">loudness (dB FS)</text>\n</g>\n";
  o << "<rect x=\"" << kLeft << "\" y=\"" << kTop << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"none\" stroke=\"#333\"/>\n";
  // The two series.
  const auto series = [&](std::span<const double> v, auto y_of, const char* colour,
                          const char* id) {
    o << "<polyline id=\"" << id << "\" fill=\"none\" stroke=\"" << colour
      << "\" stroke-width=\"1.5\" points=\"";
    for (size_t i = 0; i < n; ++i)
      o << (i ? " " : "") << num(x_of(static_cast<double>(i) / fps)) << "," << num(y_of(v[i]));
    o << "\"/>\n";
  };
  series(loudness, y_db, "#999", "loudness");
  series(opening, y_open, "#c00", "mouth");
  o << "</svg>\n";
  Status st = write_file_atomically(path, o.str());
  if (!st.ok()) return Error(st.error()).context("writing the mouth plot " + path);
  return Status::Ok();
}

Status write_mouth_csv(const std::string& path, std::span<const double> opening,
                       std::span<const double> loudness, int fps) {
  std::ostringstream o;
  o << "frame,time_s,mouth_mm,loudness_db\n";
  const size_t n = std::min(opening.size(), loudness.size());
  char line[96];
  for (size_t i = 0; i < n; ++i) {
    std::snprintf(line, sizeof line, "%zu,%.4f,%.4f,%.2f\n", i, static_cast<double>(i) / fps,
                  opening[i], loudness[i]);
    o << line;
  }
  Status st = write_file_atomically(path, o.str());
  if (!st.ok()) return Error(st.error()).context("writing " + path);
  return Status::Ok();
}

Status write_phone_gap_plot(const std::string& path, const std::string& title,
                            std::span<const double> gap, int fps,
                            std::span<const inference::PhoneSpan> phones, double closed_mm) {
  const size_t n = gap.size();
  if (n == 0 || fps <= 0) return Error(Errc::kInvalidArgument, path + ": no frame to plot");
  double seconds = static_cast<double>(n) / fps;
  for (const auto& p : phones) seconds = std::max(seconds, p.end_s);
  const double top = std::max(closed_mm * 2, *std::max_element(gap.begin(), gap.end())) * 1.05;
  // A taller plot than the mouth plot: a row of phone labels under the curve.
  constexpr double kLabels = 34;
  const double pw = kWidth - kLeft - kRight, ph = kHeight - kTop - kBottom - kLabels;
  const auto x_of = [&](double t) { return kLeft + pw * t / std::max(seconds, 1e-9); };
  const auto y_of = [&](double v) { return kTop + ph * (1.0 - std::clamp(v, 0.0, top) / top); };
  std::ostringstream o;
  o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << kWidth << "\" height=\""
    << kHeight << "\" font-family=\"sans-serif\" font-size=\"12\">\n"
    << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    << "<text x=\"" << kLeft << "\" y=\"20\" font-size=\"14\">" << escape(title) << "</text>\n";
  // Phones: a band per bilabial, a boundary line per phone, labels in a row below.
  o << "<g id=\"phones\">\n";
  for (const auto& p : phones) {
    if (p.phone == "sil") continue;
    const bool bilabial = p.phone == "p" || p.phone == "b" || p.phone == "m";
    const double x0 = x_of(p.start_s), x1 = x_of(p.end_s);
    if (bilabial)
      o << "<rect class=\"bilabial\" x=\"" << num(x0) << "\" y=\"" << kTop << "\" width=\""
        << num(std::max(x1 - x0, 1.0)) << "\" height=\"" << ph << "\" fill=\"#fbb\"/>\n";
    o << "<line x1=\"" << num(x0) << "\" y1=\"" << kTop << "\" x2=\"" << num(x0) << "\" y2=\""
      << kTop + ph + kLabels << "\" stroke=\"#ddd\"/>\n"
      << "<text class=\"phone\" x=\"" << num(0.5 * (x0 + x1)) << "\" y=\"" << kTop + ph + 22
      << "\" text-anchor=\"middle\" font-size=\"11\" fill=\"" << (bilabial ? "#c00" : "#444")
      << "\"" << (bilabial ? " font-weight=\"bold\"" : "") << ">" << escape(p.phone)
      << "</text>\n";
  }
  o << "</g>\n";
  // Axes and the threshold.
  o << "<g fill=\"#333\">\n";
  const double ts = tick_step(0, seconds, 10);
  for (double t = 0; t <= seconds + 1e-9; t += ts)
    o << "<text x=\"" << num(x_of(t)) << "\" y=\"" << kTop + ph + kLabels + 16
      << "\" text-anchor=\"middle\">" << num(t) << "</text>\n";
  o << "<text x=\"" << kLeft + pw / 2 << "\" y=\"" << kHeight - 8
    << "\" text-anchor=\"middle\">time (s)</text>\n";
  const double gs = tick_step(0, top, 5);
  for (double v = 0; v <= top; v += gs)
    o << "<text x=\"" << kLeft - 6 << "\" y=\"" << num(y_of(v) + 4) << "\" text-anchor=\"end\">"
      << num(v) << "</text>\n";
  o << "<text x=\"14\" y=\"" << kTop + ph / 2 << "\" transform=\"rotate(-90 14 " << kTop + ph / 2
    << ")\" text-anchor=\"middle\">smallest inner-lip gap (mm)</text>\n</g>\n";
  o << "<line id=\"threshold\" x1=\"" << kLeft << "\" y1=\"" << num(y_of(closed_mm)) << "\" x2=\""
    << kLeft + pw << "\" y2=\"" << num(y_of(closed_mm))
    << "\" stroke=\"#c00\" stroke-dasharray=\"4 3\"/>\n";
  o << "<rect x=\"" << kLeft << "\" y=\"" << kTop << "\" width=\"" << pw << "\" height=\"" << ph
    << "\" fill=\"none\" stroke=\"#333\"/>\n";
  o << "<polyline id=\"gap\" fill=\"none\" stroke=\"#036\" stroke-width=\"1.5\" points=\"";
  for (size_t i = 0; i < n; ++i)
    o << (i ? " " : "") << num(x_of(static_cast<double>(i) / fps)) << "," << num(y_of(gap[i]));
  o << "\"/>\n</svg>\n";
  Status st = write_file_atomically(path, o.str());
  if (!st.ok()) return Error(st.error()).context("writing the lip plot " + path);
  return Status::Ok();
}

}  // namespace mt::cli
