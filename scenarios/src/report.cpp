// The session report's HTML (report.h).
#include "vasculab/scenarios/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "vasculab/common/strings.h"

namespace vasculab {

namespace {

using Json = nlohmann::json;

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      default: o += c;
    }
  }
  return o;
}

std::string num(double v, int digits = 4) { return format_number(v, digits); }

// a line plot of series over time, as SVG: time on x, values on y, one polyline per series
std::string plot(const std::string& title, const std::string& unit, const std::vector<std::vector<std::array<double, 2>>>& series,
                 const std::vector<std::string>& names, double threshold = NAN, const std::string& threshold_name = "") {
  const double W = 720, H = 220, L = 60, R = 150, T = 24, B = 34;
  double t0 = 1e300, t1 = -1e300, y0 = 0, y1 = -1e300;
  for (const auto& s : series)
    for (const auto& p : s) t0 = std::min(t0, p[0]), t1 = std::max(t1, p[0]), y1 = std::max(y1, p[1]), y0 = std::min(y0, p[1]);
  if (std::isfinite(threshold)) y1 = std::max(y1, threshold * 1.1);
  if (!(t1 > t0)) t0 = 0, t1 = 1;
  if (!(y1 > y0)) y1 = y0 + 1;
  auto X = [&](double t) { return L + (t - t0) / (t1 - t0) * (W - L - R); };
  auto Y = [&](double y) { return H - B - (y - y0) / (y1 - y0) * (H - T - B); };
  static const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd"};
  std::ostringstream o;
  o << "<svg xmlns='http://www.w3.org/2000/svg' width='" << W << "' height='" << H << "' role='img' aria-label='" << esc(title) << "'>";
  o << "<text x='" << L << "' y='16' font-size='13' font-weight='bold'>" << esc(title) << "</text>";
  o << "<line x1='" << L << "' y1='" << H - B << "' x2='" << W - R << "' y2='" << H - B << "' stroke='#444'/>";
  o << "<line x1='" << L << "' y1='" << T << "' x2='" << L << "' y2='" << H - B << "' stroke='#444'/>";
  for (int k = 0; k <= 4; ++k) {
    const double y = y0 + (y1 - y0) * k / 4.0, t = t0 + (t1 - t0) * k / 4.0;
    o << "<text x='" << L - 6 << "' y='" << Y(y) + 4 << "' font-size='10' text-anchor='end'>" << num(y, 3) << "</text>";
    o << "<text x='" << X(t) << "' y='" << H - B + 14 << "' font-size='10' text-anchor='middle'>" << num(t, 3) << "</text>";
  }
  o << "<text x='" << (L + W - R) / 2 << "' y='" << H - 4 << "' font-size='11' text-anchor='middle'>time (s)</text>";
  o << "<text x='12' y='" << (T + H - B) / 2 << "' font-size='11' transform='rotate(-90 12 " << (T + H - B) / 2 << ")' text-anchor='middle'>"
    << esc(unit) << "</text>";
  if (std::isfinite(threshold)) {
    o << "<line x1='" << L << "' y1='" << Y(threshold) << "' x2='" << W - R << "' y2='" << Y(threshold)
      << "' stroke='#ff7f0e' stroke-dasharray='5,4'/><text x='" << W - R + 6 << "' y='" << Y(threshold) + 4
      << "' font-size='10' fill='#ff7f0e'>" << esc(threshold_name) << "</text>";
  }
  for (size_t s = 0; s < series.size(); ++s) {
    o << "<polyline fill='none' stroke-width='1.4' stroke='" << colours[s % 4] << "' points='";
    // at most ~2000 points per line
    const size_t stride = std::max<size_t>(1, series[s].size() / 2000);
    for (size_t i = 0; i < series[s].size(); i += stride) o << num(X(series[s][i][0]), 6) << "," << num(Y(series[s][i][1]), 6) << " ";
    o << "'/>";
    o << "<text x='" << W - R + 6 << "' y='" << T + 14 * (s + 1) << "' font-size='11' fill='" << colours[s % 4] << "'>" << esc(names[s]) << "</text>";
  }
  o << "</svg>";
  return o.str();
}

}  // namespace

std::string base64(const std::vector<uint8_t>& b) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string o;
  o.reserve((b.size() + 2) / 3 * 4);
  for (size_t i = 0; i < b.size(); i += 3) {
    const uint32_t n = (static_cast<uint32_t>(b[i]) << 16) | (i + 1 < b.size() ? static_cast<uint32_t>(b[i + 1]) << 8 : 0u) |
                       (i + 2 < b.size() ? static_cast<uint32_t>(b[i + 2]) : 0u);
    o += t[(n >> 18) & 63];
    o += t[(n >> 12) & 63];
    o += i + 1 < b.size() ? t[(n >> 6) & 63] : '=';
    o += i + 2 < b.size() ? t[n & 63] : '=';
  }
  return o;
}

std::string session_report_html(const ReportInputs& in) {
  const Json a = Json::parse(in.assessment_json.empty() ? "{}" : in.assessment_json);
  std::ostringstream o;
  o << "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'><title>Vasculab session report: " << esc(in.title) << "</title>"
    << "<style>body{font-family:sans-serif;margin:24px;max-width:1000px}table{border-collapse:collapse;margin:8px 0}"
       "td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}th{background:#f3f3f3}.pass{color:#1a7f37;font-weight:bold}"
       ".fail{color:#c62828;font-weight:bold}figure{margin:12px 0}figcaption{font-size:12px;color:#555}</style></head><body>\n";
  o << "<h1>Session report: " << esc(in.title) << "</h1>\n";
  o << "<p>Scenario <code>" << esc(in.scenario_id) << "</code>, trainee <code>" << esc(in.trainee) << "</code>; journal <code>" << esc(in.journal)
    << "</code>; build <code>" << esc(in.build) << "</code>.</p>\n";
  const bool all = a.value("all_targets_reached", false);
  o << "<h2>Outcome</h2><p>Score <b>" << num(a.value("score", 0.0), 3) << "</b> / 100; "
    << (all ? "<span class='pass'>every target reached</span>" : "<span class='fail'>not every target reached</span>") << ".</p>\n";
  o << "<table><tr><th>target</th><th>reached</th><th>time (s)</th></tr>";
  const Json targets = a.value("targets", Json::array()), criteria = a.value("criteria", Json::array());
  for (const Json& t : targets)
    o << "<tr><td>" << esc(t.value("name", "")) << "</td><td class='" << (t.value("reached", false) ? "pass'>yes" : "fail'>no") << "</td><td>"
      << (t.at("time_s").is_number() ? num(t.at("time_s").get<double>()) : std::string("&ndash;")) << "</td></tr>";
  o << "</table>\n<h2>Criteria</h2><table><tr><th>criterion</th><th>value</th><th>threshold</th><th>weight</th><th>result</th></tr>";
  for (const Json& c : criteria)
    o << "<tr><td>" << esc(c.value("criterion", "")) << "</td><td>" << num(c.value("value", 0.0)) << "</td><td>" << num(c.value("threshold", 0.0))
      << "</td><td>" << num(c.value("weight", 0.0)) << "</td><td class='" << (c.value("passed", false) ? "pass'>pass" : "fail'>fail") << "</td></tr>";
  o << "</table>\n<h2>Metrics</h2><table><tr><th>metric</th><th>value</th></tr>";
  const Json metrics = a.value("metrics", Json::object());
  for (const auto& [k, v] : metrics.items()) {
    if (v.is_array()) {
      for (const Json& e : v) o << "<tr><td>" << esc(k + " (" + e.value("instrument", "") + ")") << "</td><td>" << num(e.value("tip_path_mm", 0.0)) << "</td></tr>";
    } else {
      o << "<tr><td>" << esc(k) << "</td><td>" << (v.is_number() ? num(v.get<double>()) : esc(v.dump())) << "</td></tr>";
    }
  }
  o << "</table>\n<h2>Over time</h2>\n";
  std::vector<std::array<double, 2>> force, fluoro;
  std::vector<std::vector<std::array<double, 2>>> depth(std::min<size_t>(3, in.roles.size()));
  for (const SessionSample& s : in.samples) {
    force.push_back({s.time_s, s.max_wall_force_N});
    fluoro.push_back({s.time_s, s.fluoro ? 1.0 : 0.0});
    for (size_t r = 0; r < depth.size(); ++r) depth[r].push_back({s.time_s, s.depth_mm[r]});
  }
  double unsafe = NAN;
  if (a.contains("unsafe_force_N")) unsafe = a.at("unsafe_force_N").get<double>();
  o << "<figure>" << plot("Largest wall contact force", "N", {force}, {"wall force"}, unsafe, "unsafe") << "</figure>\n";
  std::vector<std::string> names(in.roles.begin(), in.roles.begin() + static_cast<std::ptrdiff_t>(depth.size()));
  o << "<figure>" << plot("Insertion depth", "mm", depth, names) << "</figure>\n";
  o << "<figure>" << plot("Fluoroscopy (pedal down = 1)", "on", {fluoro}, {"fluoroscopy"}) << "</figure>\n";
  if (!in.fluoro_png.empty()) {
    o << "<h2>Fluoroscopy</h2><figure><svg xmlns='http://www.w3.org/2000/svg' width='" << in.fluoro_width * 2 << "' height='"
      << in.fluoro_height * 2 << "' viewBox='0 0 " << in.fluoro_width << " " << in.fluoro_height << "'><image width='" << in.fluoro_width
      << "' height='" << in.fluoro_height << "' href='data:image/png;base64," << base64(in.fluoro_png) << "'/><polyline fill='none' stroke='#ffcc00' stroke-width='0.8' points='";
    for (const auto& p : in.tip_path_px)
      if (std::isfinite(p[0]) && std::isfinite(p[1])) o << num(p[0], 6) << "," << num(p[1], 6) << " ";
    o << "'/></svg><figcaption>The frame of greatest contrast, the tip's path over the session in yellow.</figcaption></figure>\n";
  }
  if (!in.view3d_png.empty())
    o << "<h2>Vessel, coloured by wall force</h2><figure><img alt='the vessel coloured by the largest wall force at each point' src='data:image/png;base64,"
      << base64(in.view3d_png) << "'><figcaption>The largest wall contact force (N) felt at each point of the lumen over the session"
      << (in.view3d_clip_N > 0 ? ", the scale clipped at " + num(in.view3d_clip_N) + " N" : std::string()) << ".</figcaption></figure>\n";
  o << "<h2>Events</h2><table><tr><th>time (s)</th><th>event</th><th>index</th><th>value</th></tr>";
  for (const SessionEvent& e : in.events)
    o << "<tr><td>" << num(e.time_s) << "</td><td>" << to_string(e.kind) << "</td><td>" << e.index << "</td><td>" << num(e.value) << "</td></tr>";
  o << "</table>\n</body></html>\n";
  return o.str();
}

}  // namespace vasculab
