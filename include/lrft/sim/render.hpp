#pragma once
/// \file
/// Pictures of an episode as SVG: a top view (x forward pointing up, y to the left) and a side
/// view (x to the right, z up) of the table, objects, drawers, the tool path (start: ring, end:
/// dot) and the outcome.
#include "lrft/sim/env.hpp"

#include <algorithm>
#include <cstdio>
#include <sstream>
#include <string>

namespace lrft::sim {

namespace detail {
inline std::string svg_color(const std::array<std::uint8_t, 3>& c) {
  char buffer[16];
  std::snprintf(buffer, sizeof buffer, "#%02x%02x%02x", c[0], c[1], c[2]);
  return buffer;
}
inline std::string svg_escape(const std::string& text) {
  std::string out;
  for (const char ch : text) {
    switch (ch) {
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}
}  // namespace detail

/// An SVG document showing `env`'s current scene and the tool path since reset.
[[nodiscard]] inline std::string render_svg(const Env& env) {
  const Scene& scene = env.scene();
  // Bounds of everything drawn, in metres.
  double x0 = 0, x1 = 0.3, y0 = -0.2, y1 = 0.2, z0 = scene.table_height - 0.02,
         z1 = scene.table_height + 0.3;
  auto grow = [&](const Eigen::Vector3d& p, double r) {
    x0 = std::min(x0, p.x() - r);
    x1 = std::max(x1, p.x() + r);
    y0 = std::min(y0, p.y() - r);
    y1 = std::max(y1, p.y() + r);
    z0 = std::min(z0, p.z() - r);
    z1 = std::max(z1, p.z() + r);
  };
  for (const auto& o : scene.objects) grow(o.position, o.half_diagonal() + o.half_extents.z());
  for (const auto& d : scene.drawers) grow(d.handle(), 0.05);
  for (const auto& p : env.tool_path()) grow(p, 0.03);
  grow(Eigen::Vector3d::Zero(), 0.05);
  const double scale = 900.0;  // pixels per metre
  const double pad = 20, view_w = (y1 - y0) * scale, top_h = (x1 - x0) * scale;
  const double side_w = (x1 - x0) * scale, side_h = (z1 - z0) * scale;
  const double width = pad * 3 + view_w + side_w, height = pad * 2 + std::max(top_h, side_h) + 60;
  // Top view: screen u = pad + (y1 - y) * scale, v = pad + 40 + (x1 - x) * scale.
  auto tu = [&](double y) { return pad + (y1 - y) * scale; };
  auto tv = [&](double x) { return pad + 40 + (x1 - x) * scale; };
  // Side view: u = 2 pad + view_w + (x - x0) * scale, v = pad + 40 + (z1 - z) * scale.
  auto su = [&](double x) { return 2 * pad + view_w + (x - x0) * scale; };
  auto sv = [&](double z) { return pad + 40 + (z1 - z) * scale; };

  std::ostringstream svg;
  svg.precision(5);
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height
      << "\" font-family=\"sans-serif\" font-size=\"13\">\n";
  svg << "<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n";
  svg << "<text x=\"" << pad << "\" y=\"20\">" << detail::svg_escape(env.task().name) << " ("
      << env.robot().name() << "): \"" << detail::svg_escape(env.instruction()) << "\" - "
      << (env.success() ? "success" : "not solved") << " after " << env.steps()
      << " steps</text>\n";
  svg << "<text x=\"" << pad << "\" y=\"" << pad + 34
      << "\" fill=\"#666\">top view (x up, y left)</text>\n";
  svg << "<text x=\"" << 2 * pad + view_w << "\" y=\"" << pad + 34
      << "\" fill=\"#666\">side view (x right, z up)</text>\n";
  // Table.
  svg << "<rect x=\"" << pad << "\" y=\"" << pad + 40 << "\" width=\"" << view_w << "\" height=\""
      << top_h << "\" fill=\"#f3ead9\"/>\n";
  svg << "<rect x=\"" << su(x0) << "\" y=\"" << sv(scene.table_height) << "\" width=\"" << side_w
      << "\" height=\"" << (scene.table_height - z0) * scale << "\" fill=\"#d9c7a3\"/>\n";
  // Robot base.
  svg << "<circle cx=\"" << tu(0) << "\" cy=\"" << tv(0) << "\" r=\"12\" fill=\"#444\"/>\n";
  for (const auto& d : scene.drawers) {
    const Eigen::Vector3d h = d.handle();
    const Eigen::Vector3d c = h - d.axis * d.half_extents.x();
    svg << "<rect x=\"" << tu(c.y() + d.half_extents.y()) << "\" y=\""
        << tv(c.x() + d.half_extents.x()) << "\" width=\"" << 2 * d.half_extents.y() * scale
        << "\" height=\"" << 2 * d.half_extents.x() * scale
        << "\" fill=\"none\" stroke=\"#8a5a2b\" stroke-dasharray=\"4 3\"/>\n";
    svg << "<rect x=\"" << su(c.x() - d.half_extents.x()) << "\" y=\""
        << sv(h.z() + d.half_extents.z()) << "\" width=\"" << 2 * d.half_extents.x() * scale
        << "\" height=\"" << 2 * d.half_extents.z() * scale
        << "\" fill=\"#e8d2b0\" stroke=\"#8a5a2b\"/>\n";
    svg << "<circle cx=\"" << su(h.x()) << "\" cy=\"" << sv(h.z())
        << "\" r=\"4\" fill=\"#8a5a2b\"/>\n";
  }
  // Objects: big supports first so that small things stay visible.
  std::vector<std::size_t> order(scene.objects.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return scene.objects[a].half_diagonal() > scene.objects[b].half_diagonal();
  });
  for (const std::size_t i : order) {
    const Object& o = scene.objects[i];
    const std::string fill = detail::svg_color(o.color);
    const auto& p = o.position;
    const auto& h = o.half_extents;
    if (o.shape == Shape::box) {
      svg << "<rect x=\"" << -h.y() * scale << "\" y=\"" << -h.x() * scale << "\" width=\""
          << 2 * h.y() * scale << "\" height=\"" << 2 * h.x() * scale << "\" fill=\"" << fill
          << "\" stroke=\"#333\" transform=\"translate(" << tu(p.y()) << " " << tv(p.x())
          << ") rotate(" << -o.yaw * 180.0 / 3.141592653589793 << ")\"/>\n";
    } else {
      svg << "<circle cx=\"" << tu(p.y()) << "\" cy=\"" << tv(p.x()) << "\" r=\"" << h.x() * scale
          << "\" fill=\"" << fill << "\" stroke=\"#333\"/>\n";
    }
    const double hx = o.shape == Shape::box
                          ? std::abs(std::cos(o.yaw)) * h.x() + std::abs(std::sin(o.yaw)) * h.y()
                          : h.x();
    if (o.shape == Shape::sphere) {
      svg << "<circle cx=\"" << su(p.x()) << "\" cy=\"" << sv(p.z()) << "\" r=\"" << h.x() * scale
          << "\" fill=\"" << fill << "\" stroke=\"#333\"/>\n";
    } else {
      svg << "<rect x=\"" << su(p.x() - hx) << "\" y=\"" << sv(p.z() + h.z()) << "\" width=\""
          << 2 * hx * scale << "\" height=\"" << 2 * h.z() * scale << "\" fill=\"" << fill
          << "\" stroke=\"#333\"/>\n";
    }
    svg << "<text x=\"" << tu(p.y()) + 4 << "\" y=\"" << tv(p.x()) - 4 << "\" font-size=\"10\">"
        << detail::svg_escape(o.name) << "</text>\n";
  }
  // Tool path.
  const auto& path = env.tool_path();
  std::ostringstream top, side;
  for (const auto& p : path) {
    top << tu(p.y()) << "," << tv(p.x()) << " ";
    side << su(p.x()) << "," << sv(p.z()) << " ";
  }
  svg << "<polyline points=\"" << top.str()
      << "\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>\n";
  svg << "<polyline points=\"" << side.str()
      << "\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>\n";
  if (!path.empty()) {
    const auto& a = path.front();
    const auto& b = path.back();
    svg << "<circle cx=\"" << tu(a.y()) << "\" cy=\"" << tv(a.x())
        << "\" r=\"6\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>\n";
    svg << "<circle cx=\"" << tu(b.y()) << "\" cy=\"" << tv(b.x())
        << "\" r=\"5\" fill=\"#d62728\"/>\n";
    svg << "<circle cx=\"" << su(a.x()) << "\" cy=\"" << sv(a.z())
        << "\" r=\"6\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>\n";
    svg << "<circle cx=\"" << su(b.x()) << "\" cy=\"" << sv(b.z())
        << "\" r=\"5\" fill=\"#d62728\"/>\n";
  }
  svg << "<text x=\"" << pad << "\" y=\"" << height - 10 << "\" fill=\""
      << (env.success() ? "#2ca02c" : "#d62728") << "\" font-size=\"16\">"
      << (env.success() ? "SUCCESS" : "NOT SOLVED") << "</text>\n";
  svg << "</svg>\n";
  return svg.str();
}

}  // namespace lrft::sim
