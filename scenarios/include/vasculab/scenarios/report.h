#pragma once
// The session report (issue 11 `vasculab report FILE -o report.html`): one self-contained HTML
// page: the metrics table with each criterion's pass/fail, plots of wall force, insertion depth
// and fluoroscopy use over time (inline SVG), a fluoroscopy snapshot with the tip's path drawn
// over it, and a 3-D snapshot of the vessel coloured by wall force (images inline as data URIs).
#include <cstdint>
#include <string>
#include <vector>

#include "vasculab/scenarios/session.h"

namespace vasculab {

struct ReportInputs {
  std::string title;                 ///< the scenario's title (or id)
  std::string scenario_id, trainee, journal, build;
  std::string assessment_json;       ///< targets, metrics, criteria, score (as metrics.json)
  std::vector<std::string> roles;    ///< instrument names, rod order
  std::vector<SessionSample> samples;
  std::vector<SessionEvent> events;
  std::vector<uint8_t> fluoro_png;   ///< a PNG (may be empty)
  int fluoro_width = 0, fluoro_height = 0;
  std::vector<std::array<double, 2>> tip_path_px;  ///< the tip's path on the fluoroscopy picture, pixels
  std::vector<uint8_t> view3d_png;   ///< a PNG (may be empty)
  double view3d_clip_N = 0.0;        ///< the 3-D view's colour scale ends here (0: not clipped)
};

/// The page. Plain HTML5 with inline SVG and base64 images; no script, no external resource.
std::string session_report_html(const ReportInputs& in);

/// RFC 4648 base64 of `bytes`.
std::string base64(const std::vector<uint8_t>& bytes);

}  // namespace vasculab
