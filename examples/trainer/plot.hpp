#pragma once
/// \file
/// Plain SVG plots a person can open in a browser: grouped bars (success rate per task and
/// method), line charts (RFT reward curves: total, QACR, CTAR, FCR, validity) and a success
/// matrix (stage x task, shaded by the rate, blank before a task is learned).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <iterator>
#include <string>
#include <vector>

namespace lrft::examples::trainer {

/// One method's values, one per category.
struct BarSeries {
  std::string name;            ///< Legend entry.
  std::vector<double> values;  ///< In [0, 1].
};

namespace detail {

inline const char* palette(std::size_t i) {
  static const char* colors[] = {"#7f7f7f", "#1f77b4", "#d62728", "#2ca02c",
                                 "#9467bd", "#ff7f0e", "#17becf"};
  return colors[i % 7];
}

inline std::string escape(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '<')
      out += "&lt;";
    else if (c == '>')
      out += "&gt;";
    else if (c == '&')
      out += "&amp;";
    else
      out += c;
  }
  return out;
}

inline std::string fmt(const char* format, double a, double b = 0, double c = 0, double d = 0) {
  char buf[128];
  std::snprintf(buf, sizeof buf, format, a, b, c, d);
  return buf;
}

inline std::string header(double w, double h, const std::string& title) {
  return fmt("<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" viewBox=\"0 "
             "0 %.0f %.0f\" "
             "font-family=\"sans-serif\" font-size=\"11\">\n",
             w, h, w, h) +
         fmt("<rect width=\"%.0f\" height=\"%.0f\" fill=\"white\"/>\n", w, h) +
         "<text x=\"10\" y=\"18\" font-size=\"13\" font-weight=\"bold\">" + escape(title) +
         "</text>\n";
}

}  // namespace detail

/// Grouped bars: one group per category, one bar per series; y from 0 to 1.
[[nodiscard]] inline std::string bar_chart_svg(const std::string& title,
                                               const std::vector<std::string>& categories,
                                               const std::vector<BarSeries>& series) {
  const double left = 50, top = 40, plot_h = 220,
               group_w = std::max(40.0, 14.0 * static_cast<double>(series.size()) + 12);
  const double plot_w = group_w * static_cast<double>(categories.size());
  const double w = left + plot_w + 150, h = top + plot_h + 130;
  std::string svg = detail::header(w, h, title);
  for (int i = 0; i <= 4; ++i) {
    const double y = top + plot_h - plot_h * i / 4.0;
    svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>\n",
                       left, y, left + plot_w, y);
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%.2f</text>\n", left - 4,
                       y + 4, i / 4.0);
  }
  const double bar_w =
      (group_w - 12) / static_cast<double>(std::max<std::size_t>(1, series.size()));
  for (std::size_t c = 0; c < categories.size(); ++c) {
    const double x0 = left + group_w * static_cast<double>(c) + 6;
    for (std::size_t s = 0; s < series.size(); ++s) {
      const double v =
          c < series[s].values.size() ? std::clamp(series[s].values[c], 0.0, 1.0) : 0.0;
      svg += detail::fmt("<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" ",
                         x0 + bar_w * static_cast<double>(s), top + plot_h - plot_h * v, bar_w - 1,
                         plot_h * v) +
             "fill=\"" + detail::palette(s) + "\"/>\n";
    }
    svg += detail::fmt("<text transform=\"translate(%.1f,%.1f) rotate(40)\">", x0 + 4,
                       top + plot_h + 12) +
           detail::escape(categories[c]) + "</text>\n";
  }
  svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\"/>\n",
                     left, top + plot_h, left + plot_w, top + plot_h);
  for (std::size_t s = 0; s < series.size(); ++s) {
    const double y = top + 14 + 16 * static_cast<double>(s);
    svg += detail::fmt("<rect x=\"%.1f\" y=\"%.1f\" width=\"10\" height=\"10\" ",
                       left + plot_w + 14, y - 9) +
           "fill=\"" + detail::palette(s) + "\"/>\n";
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\">", left + plot_w + 28, y) +
           detail::escape(series[s].name) + "</text>\n";
  }
  return svg + "</svg>\n";
}

/// Reward curves from rows {"total", "qacr", "ctar", "fcr", "validity", "validity_explained",
/// "zero_variance_groups", ...}, one per step.
[[nodiscard]] inline std::string reward_curve_svg(const std::string& title,
                                                  const nlohmann::json& rows) {
  const double left = 50, top = 40, plot_w = 560, plot_h = 240, w = left + plot_w + 170,
               h = top + plot_h + 50;
  std::string svg = detail::header(w, h, title);
  const double n = std::max<double>(1.0, static_cast<double>(rows.size()) - 1);
  const double y_max = 1.1;
  for (int i = 0; i <= 5; ++i) {
    const double v = y_max * i / 5.0, y = top + plot_h - plot_h * v / y_max;
    svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>\n",
                       left, y, left + plot_w, y);
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%.2f</text>\n", left - 4,
                       y + 4, v);
  }
  // Validity first, so that FCR (equal to it for the process reward) is drawn over it; the two
  // learning-signal statistics dashed.
  const char* keys[] = {
      "validity", "total", "qacr", "ctar", "fcr", "validity_explained", "zero_variance_groups"};
  const char* colors[] = {"#bbbbbb", "#000000", "#1f77b4", "#d62728",
                          "#2ca02c", "#9467bd", "#ff7f0e"};
  constexpr std::size_t kCurves = std::size(keys);
  for (std::size_t k = 0; k < kCurves; ++k) {
    std::string points;
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const double v = std::clamp(rows[i].value(keys[k], 0.0), 0.0, y_max);
      points += detail::fmt("%.1f,%.1f ", left + plot_w * static_cast<double>(i) / n,
                            top + plot_h - plot_h * v / y_max);
    }
    svg += std::string("<polyline fill=\"none\" stroke-width=\"") + (k == 0 ? "4" : "1.5") +
           "\" stroke=\"" + colors[k] + (k >= 5 ? "\" stroke-dasharray=\"4 3" : "") +
           "\" points=\"" + points + "\"/>\n";
    const double y = top + 14 + 16 * static_cast<double>(k);
    svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" ", left + plot_w + 10,
                       y - 4, left + plot_w + 26, y - 4) +
           "stroke=\"" + colors[k] + "\" stroke-width=\"2\"/>\n";
    svg +=
        detail::fmt("<text x=\"%.1f\" y=\"%.1f\">", left + plot_w + 30, y) + keys[k] + "</text>\n";
  }
  svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"black\"/>\n",
                     left, top + plot_h, left + plot_w, top + plot_h);
  svg += detail::fmt(
      "<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">GRPO step (%.0f steps)</text>\n",
      left + plot_w / 2, top + plot_h + 30, static_cast<double>(rows.size()));
  return svg + "</svg>\n";
}

/// One labelled point of a scatter plot.
struct ScatterPoint {
  std::string series;  ///< Legend entry (one colour per series).
  std::string label;   ///< Written beside the point.
  double x = 0;        ///< Horizontal value.
  double y = 0;        ///< Vertical value, in [0, 1].
};

/// A scatter plot with y from 0 to 1 and x over the points' range (0 included).
[[nodiscard]] inline std::string scatter_svg(const std::string& title, const std::string& x_label,
                                             const std::string& y_label,
                                             const std::vector<ScatterPoint>& points) {
  const double left = 60, top = 40, plot_w = 480, plot_h = 260, w = left + plot_w + 150,
               h = top + plot_h + 60;
  std::string svg = detail::header(w, h, title);
  double lo = 0, hi = 0;
  for (const auto& p : points) {
    lo = std::min(lo, p.x);
    hi = std::max(hi, p.x);
  }
  if (hi - lo < 0.1) hi = lo + 0.1;
  const double pad = 0.05 * (hi - lo);
  lo -= pad;
  hi += pad;
  auto px = [&](double x) { return left + plot_w * (x - lo) / (hi - lo); };
  auto py = [&](double y) { return top + plot_h - plot_h * std::clamp(y, 0.0, 1.0); };
  for (int i = 0; i <= 5; ++i) {
    const double v = i / 5.0;
    svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#ddd\"/>\n",
                       left, py(v), left + plot_w, py(v));
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%.1f</text>\n", left - 4,
                       py(v) + 4, v);
    const double xv = lo + (hi - lo) * i / 5.0;
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%.2f</text>\n", px(xv),
                       top + plot_h + 16, xv);
  }
  svg += detail::fmt("<line x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\" stroke=\"#999\"/>\n",
                     px(0), top, px(0), top + plot_h);
  std::vector<std::string> series;
  for (const auto& p : points) {
    if (std::find(series.begin(), series.end(), p.series) == series.end())
      series.push_back(p.series);
  }
  for (const auto& p : points) {
    const auto k = static_cast<std::size_t>(std::find(series.begin(), series.end(), p.series) -
                                            series.begin());
    svg += detail::fmt("<circle cx=\"%.1f\" cy=\"%.1f\" r=\"5\" ", px(p.x), py(p.y)) + "fill=\"" +
           detail::palette(k + 1) + "\"/>\n";
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\">", px(p.x) + 7, py(p.y) - 6) +
           detail::escape(p.label) + "</text>\n";
  }
  for (std::size_t k = 0; k < series.size(); ++k) {
    const double y = top + 14 + 16 * static_cast<double>(k);
    svg += detail::fmt("<circle cx=\"%.1f\" cy=\"%.1f\" r=\"5\" ", left + plot_w + 18, y - 4) +
           "fill=\"" + detail::palette(k + 1) + "\"/>\n";
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\">", left + plot_w + 30, y) +
           detail::escape(series[k]) + "</text>\n";
  }
  svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">", left + plot_w / 2,
                     top + plot_h + 40) +
         detail::escape(x_label) + "</text>\n";
  svg += detail::fmt("<text transform=\"translate(%.1f,%.1f) rotate(-90)\" text-anchor=\"middle\">",
                     16, top + plot_h / 2) +
         detail::escape(y_label) + "</text>\n";
  return svg + "</svg>\n";
}

/// The success matrix: rows are stages, columns tasks; null cells are blank.
[[nodiscard]] inline std::string matrix_svg(const std::string& title,
                                            const std::vector<std::string>& tasks,
                                            const nlohmann::json& matrix) {
  const double left = 70, top = 40, cell = 46,
               w = std::max(560.0, left + cell * static_cast<double>(tasks.size()) + 20);
  const double h = top + cell * static_cast<double>(matrix.size()) + 140;
  std::string svg = detail::header(w, h, title);
  for (std::size_t s = 0; s < matrix.size(); ++s) {
    const double y = top + cell * static_cast<double>(s);
    svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">stage %.0f</text>\n",
                       left - 6, y + cell / 2 + 4, static_cast<double>(s));
    for (std::size_t k = 0; k < matrix[s].size(); ++k) {
      const double x = left + cell * static_cast<double>(k);
      if (matrix[s][k].is_null()) continue;
      const double v = std::clamp(matrix[s][k].get<double>(), 0.0, 1.0);
      const int shade = static_cast<int>(255 - 200 * v);
      svg += detail::fmt(
                 "<rect x=\"%.1f\" y=\"%.1f\" width=\"%.1f\" height=\"%.1f\" stroke=\"white\" ", x,
                 y, cell, cell) +
             detail::fmt("fill=\"rgb(%.0f,%.0f,255)\"/>\n", shade, shade);
      svg += detail::fmt("<text x=\"%.1f\" y=\"%.1f\" text-anchor=\"middle\">%.2f</text>\n",
                         x + cell / 2, y + cell / 2 + 4, v);
    }
  }
  for (std::size_t k = 0; k < tasks.size(); ++k) {
    svg += detail::fmt("<text transform=\"translate(%.1f,%.1f) rotate(40)\">",
                       left + cell * static_cast<double>(k) + 8,
                       top + cell * static_cast<double>(matrix.size()) + 12) +
           detail::escape(tasks[k]) + "</text>\n";
  }
  return svg + "</svg>\n";
}

}  // namespace lrft::examples::trainer
