// `vasculab segment vesselness`: the multi-scale Hessian line filter (vesselness.h).
#include <cmath>
#include <iostream>
#include <memory>
#include <sstream>

#include "cli_common.h"
#include "vasculab/common/error.h"
#include "vasculab/common/progress.h"
#include "vasculab/modeller/vesselness.h"

namespace vasculab::cli {

namespace {

// "MIN:MAX:STEP" in mm
std::vector<double> parse_radii(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ':')) {
    try {
      size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      v.clear();
      break;
    }
  }
  if (v.size() != 3 || text.back() == ':')
    throw InputError("--radii", "'" + text + "' is not MIN:MAX:STEP (three numbers in mm separated by ':', e.g. 1:5:1)");
  return sigmas_for_radii(v[0], v[1], v[2]);
}

}  // namespace

void register_segment_vesselness(CLI::App& segment_group) {
  struct Args {
    std::string in, out, radii, sigmas, measure = "sato", combine = "sum", output_type = "float";
    double alpha1 = 0.5, alpha2 = 2.0, alpha = 0.5, beta = 0.5, c = 0.0, threshold = 0.0;
    double clip_above = std::numeric_limits<double>::quiet_NaN();
    int threads = 2;
    bool dark = false, no_clamp = false, normalize = false, no_rescale = false, quiet = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = segment_group.add_subcommand(
      "vesselness",
      "Multi-scale Hessian line filter (the thesis's Hessian Vesselness Tool): per Gaussian scale, Sato's measure "
      "(two-branch similarity, as itk::Hessian3DToVesselnessMeasureImageFilter) or Frangi's, thresholded, clamped "
      "at 1, then summed (or maxed) across scales; written scaled to 0..1. A radius r (mm) is filtered at Gaussian "
      "sigma = r/sqrt(2), where a solid tube of radius r gives its strongest scale-normalised response. With "
      "`--sigmas S --threshold 0 --no-clamp --no-rescale` the output is ITK's raw measure.");
  sub->add_option("-i,--input", args->in, "input image (CT in HU, any readable format)")->required();
  sub->add_option("-o,--output", args->out, "output image (.mha .nrrd .nii .nii.gz .vti)")->required();
  sub->add_option("--radii", args->radii,
                  "vessel radii MIN:MAX:STEP in mm (e.g. 1:5:1); each radius r becomes sigma = r/sqrt(2) mm");
  sub->add_option("--sigmas", args->sigmas, "Gaussian scales S1,S2,... in mm (instead of --radii)");
  sub->add_option("--measure", args->measure, "sato (default) or frangi");
  sub->add_option("--alpha1", args->alpha1, "Sato: similarity width when the third eigenvalue is <= 0 (default 0.5)");
  sub->add_option("--alpha2", args->alpha2, "Sato: similarity width when the third eigenvalue is > 0 (default 2.0)");
  sub->add_option("--alpha", args->alpha, "Frangi: alpha, plate-versus-line sensitivity (default 0.5)");
  sub->add_option("--beta", args->beta, "Frangi: beta, blob-versus-line sensitivity (default 0.5)");
  sub->add_option("--c", args->c,
                  "Frangi: structureness c in Hessian units (HU/mm^2, or HU with --normalize-scale); 0 (default) "
                  "uses half the largest Hessian norm at each scale");
  sub->add_flag("--dark", args->dark, "respond to dark tubes on a bright background (bright by default)");
  sub->add_option("--threshold", args->threshold,
                  "per scale, measure values below this are set to 0 (default 0: keep everything)");
  sub->add_flag("--no-clamp", args->no_clamp, "keep per-scale values above 1 (by default they are clamped to 1)");
  sub->add_option("--combine", args->combine, "across scales: sum (default, the thesis) or max");
  sub->add_flag("--normalize-scale", args->normalize,
                "multiply the Hessian by sigma^2 (ITK's NormalizeAcrossScale); off by default, as ITK");
  sub->add_option("--output-type", args->output_type,
                  "float (default: 0..1, the combined measure divided by its maximum over the volume) or uint16 "
                  "(0..65535, the same scaled by 65535)");
  sub->add_flag("--no-rescale", args->no_rescale, "float output: write the raw combined measure, not divided by its maximum");
  sub->add_option("--clip-above", args->clip_above,
                  "replace values above this HU by it before filtering (suppresses stents and calcification); off by default");
  sub->add_option("--threads", args->threads, "worker threads (default 2); the result does not depend on it");
  add_quiet(sub, args->quiet);
  sub->callback([args] {
    VesselnessOptions o;
    if (args->radii.empty() == args->sigmas.empty())
      throw InputError("--radii", "give exactly one of --radii MIN:MAX:STEP (mm) or --sigmas S1,S2,... (mm)");
    o.sigmas_mm = args->radii.empty() ? parse_numbers(args->sigmas, "--sigmas") : parse_radii(args->radii);
    if (args->measure == "sato")
      o.measure = VesselnessMeasure::Sato;
    else if (args->measure == "frangi")
      o.measure = VesselnessMeasure::Frangi;
    else
      throw InputError("--measure", "'" + args->measure + "' is not a measure; accepted: sato, frangi");
    if (args->combine == "sum")
      o.combine = ScaleCombination::Sum;
    else if (args->combine == "max")
      o.combine = ScaleCombination::Max;
    else
      throw InputError("--combine", "'" + args->combine + "' is not accepted; accepted: sum, max");
    if (args->output_type != "float" && args->output_type != "uint16")
      throw InputError("--output-type", "'" + args->output_type + "' is not accepted; accepted: float, uint16");
    if (args->no_rescale && args->output_type != "float")
      throw InputError("--no-rescale", "applies to --output-type float only");
    o.alpha1 = args->alpha1;
    o.alpha2 = args->alpha2;
    o.frangi_alpha = args->alpha;
    o.frangi_beta = args->beta;
    o.frangi_c = args->c;
    o.dark = args->dark;
    o.threshold = args->threshold;
    o.clamp = !args->no_clamp;
    o.normalize_scale = args->normalize;
    o.clip_above = args->clip_above;
    o.threads = args->threads;
    validate(o);  // before reading: bad parameters fail fast

    Progress progress(progress_style(args->quiet));
    Image<float> result;
    {
      Image<float> input;
      {
        const AnyImage any = read_input(args->in, args->quiet);
        const ImageGeometry& g = geometry_of(any);
        if (g.size[0] < 4 || g.size[1] < 4 || g.size[2] < 4)
          throw InputError(args->in, "is " + std::to_string(g.size[0]) + "x" + std::to_string(g.size[1]) + "x" +
                                         std::to_string(g.size[2]) +
                                         " voxels; the Hessian filter needs at least 4 voxels along each axis");
        input = to_float(any);
      }
      o.progress = &progress;
      result = vesselness(input, o);
    }
    progress.begin("writing " + args->out);
    if (args->output_type == "float") {
      if (!args->no_rescale) rescale_to_unit(result);
      write_image(AnyImage(std::move(result)), args->out);
    } else {
      float mx = 0.0f;
      for (float v : result.voxels) mx = std::max(mx, v);
      const double scale = mx > 0 ? 65535.0 / mx : 0.0;
      Image<uint16_t> u(result.geometry);
      for (size_t n = 0; n < u.voxels.size(); ++n)
        u.voxels[n] = static_cast<uint16_t>(std::lround(std::clamp(result.voxels[n] * scale, 0.0, 65535.0)));
      result = Image<float>();
      write_image(AnyImage(std::move(u)), args->out);
    }
    progress.end();
  });
}

}  // namespace vasculab::cli
