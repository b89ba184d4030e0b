#pragma once
// Multi-scale Hessian line filter (the thesis's Hessian Vesselness Tool, chapter 4.3.4): Sato's
// measure with the two-branch similarity function, or Frangi's, computed per Gaussian scale and
// combined across scales.
//
// Per scale sigma (mm) the Hessian is the image convolved with second and cross derivatives of a
// Gaussian, by Deriche's 4th-order recursive filters with exactly the coefficients, boundary
// handling (constant extension) and spacing treatment of itk::HessianRecursiveGaussianImageFilter:
// derivatives are per mm (anisotropic spacing is honoured; sigma is in mm along every axis), and
// not normalised across scale unless `normalize_scale`, which multiplies the Hessian by sigma^2 as
// ITK's NormalizeAcrossScale does. Eigenvalues are ordered by value, l0 <= l1 <= l2, as
// itk::Hessian3DToVesselnessMeasureImageFilter orders them.
//
// Sato (bright vessels), with lc = -l1 (= min(-l0, -l1)):
//   lc <= 0:            0
//   lc > 0, l2 <= 0:    lc * exp(-l2^2 / (2 (alpha1 lc)^2))
//   lc > 0, l2 >  0:    lc * exp(-l2^2 / (2 (alpha2 lc)^2))
// which is ITK's filter exactly (alpha1 0.5, alpha2 2.0 by default). Units: HU/mm^2 without scale
// normalisation, HU with it.
//
// Frangi (bright vessels), eigenvalues sorted by magnitude |a1| <= |a2| <= |a3|:
//   a2 >= 0 or a3 >= 0:  0
//   else: (1 - exp(-Ra^2/(2 alpha^2))) exp(-Rb^2/(2 beta^2)) (1 - exp(-S^2/(2 c^2)))
//   with Ra = |a2|/|a3|, Rb = |a1|/sqrt(|a2 a3|), S = sqrt(a1^2 + a2^2 + a3^2) (the Hessian's
//   Frobenius norm); unitless, in [0, 1).
//
// Dark vessels: the Hessian is negated before either measure.
//
// Radius to scale: a bright solid cylinder of radius r (step profile, contrast h) smoothed by a
// Gaussian of sigma has, on its axis, the two cross-section eigenvalues
//   l = -h (r^2 / (2 sigma^4)) exp(-r^2 / (2 sigma^2))        (per mm^2),
// (integrate the Gaussian's second derivative over the disc: (1/sigma^2) int_0^U (u-1) e^-u du
// with U = r^2/(2 sigma^2)). The scale-normalised response sigma^2 |l| = h U e^-U peaks at U = 1,
// i.e. sigma = r / sqrt(2); the raw response (no normalisation) peaks at sigma = r / 2. A radius
// is therefore mapped to sigma = r / sqrt(2) (radius_to_sigma_mm), the scale at which a tube of
// that radius gives its strongest scale-normalised response.
#include <array>
#include <limits>
#include <vector>

#include "vasculab/modeller/image.h"

namespace vasculab {

class Progress;

enum class VesselnessMeasure { Sato, Frangi };
enum class ScaleCombination { Sum, Max };

struct VesselnessOptions {
  std::vector<double> sigmas_mm;                    ///< Gaussian scales, mm, each > 0 (at least one)
  VesselnessMeasure measure = VesselnessMeasure::Sato;
  double alpha1 = 0.5;                              ///< Sato: similarity width for l2 <= 0 (> 0)
  double alpha2 = 2.0;                              ///< Sato: similarity width for l2 > 0 (> 0)
  double frangi_alpha = 0.5;                        ///< Frangi: plate-vs-line sensitivity (Ra), > 0
  double frangi_beta = 0.5;                         ///< Frangi: blob-vs-line sensitivity (Rb), > 0
  /// Frangi: structureness scale c, same units as the Hessian; 0 (default) uses half the largest
  /// Hessian norm S found in the volume at each scale, as Frangi et al. suggest.
  double frangi_c = 0.0;
  bool dark = false;               ///< respond to dark tubes on a bright background instead
  bool normalize_scale = false;    ///< multiply the Hessian by sigma^2 (ITK NormalizeAcrossScale)
  double threshold = 0.0;          ///< per scale: values below are set to 0 (0 keeps everything)
  bool clamp = true;               ///< per scale: values above 1 become 1 (the thesis)
  ScaleCombination combine = ScaleCombination::Sum;  ///< across scales: sum (the thesis) or max
  /// Values above this (HU) are replaced by it before filtering (stents, calcification); NaN: off.
  double clip_above = std::numeric_limits<double>::quiet_NaN();
  int threads = 2;                 ///< worker threads (>= 1); the result does not depend on it
  Progress* progress = nullptr;    ///< where to report progress (nullptr: nowhere)
};

/// The Gaussian scale (mm) for vessels of radius `radius_mm`: radius / sqrt(2) (see above).
double radius_to_sigma_mm(double radius_mm);

/// Scales for the radii MIN, MIN+STEP, ... up to MAX (inclusive, with 1e-9 tolerance), each
/// mapped by radius_to_sigma_mm. Throws InputError naming "--radii" when MIN <= 0, MIN > MAX or
/// STEP <= 0.
std::vector<double> sigmas_for_radii(double min_mm, double max_mm, double step_mm);

/// Checks the options (InputError naming the CLI option: "--sigmas" for a scale <= 0 or none,
/// "--alpha1", "--alpha2", "--alpha", "--beta", "--c", "--threshold", "--threads").
void validate(const VesselnessOptions& options);

/// Multi-scale vesselness of `image` (any intensity unit, usually HU) on the same grid: per scale
/// the measure, thresholded and clamped as the options say, then summed or maxed across scales.
/// Raw values, not rescaled (see rescale_to_unit). The image needs at least 4 voxels along each
/// axis (InputError naming "image" otherwise). Memory: besides the image, the output and three
/// float volumes of the same size (one more with clip_above, two more for Frangi with automatic
/// c), and a few slices per thread.
Image<float> vesselness(const Image<float>& image, const VesselnessOptions& options);

/// The Sato measure of one symmetric Hessian (xx, yy, zz, xy, xz, yz), bright vessels, as ITK
/// computes it; exposed for tests.
double sato_measure(const std::array<double, 6>& hessian, double alpha1, double alpha2);

/// Eigenvalues of the symmetric 3x3 matrix (xx, yy, zz, xy, xz, yz) in ascending order, closed
/// form (trigonometric method).
std::array<double, 3> symmetric_eigenvalues(const std::array<double, 6>& hessian);

/// Divides every voxel by the volume's maximum so the result spans 0..1 (unchanged when the
/// maximum is <= 0). Returns the maximum it divided by.
double rescale_to_unit(Image<float>& image);

}  // namespace vasculab
