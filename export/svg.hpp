#pragma once
// SVG figures for a safety report (docs/exports.md): the Safety Map of one cuboid and direction
// (the paper's Fig. 2, lower row) and the projections of the cuboid grid (Fig. 2, upper row).
// Every figure is a standalone SVG 1.1 document (UTF-8, no external resources) of a fixed size.
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/safety_map/payload_map.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap::exporting {

/// Per-sample (reflected mass, maximum velocity) pairs of one point: one scatter series.
struct Series {
  std::string name;
  std::vector<double> mass_kg, velocity_mps;  // same length
};

/// The payload-free tip in cuboid c and direction d: map.reflected_mass_kg and
/// map.omega_free_mps (or omega_zero_mps) at k * D + d for every sample k of the cuboid.
/// Throws InvalidInput for a bad cuboid, direction, or OmegaConstraint::kAxis (not stored).
Series map_series(const SafetyMap& map, int cuboid, int direction,
                  OmegaConstraint velocity = OmegaConstraint::kFree,
                  std::string name = "payload-free tip");

/// The Safety Map figure: log-log axes, reflected mass (kg) against velocity (m/s); one scatter
/// series per entry of `series`, one ISO/TS 15066 curve v_max(m_R) per region (force limit), and
/// one per contact on its location's region (the stricter of force and pressure). Each curve is
/// labelled with the limit that binds (force F or pressure p A) and carries it as
/// data-binding="force" or "pressure".
struct SafetyMapPlot {
  std::string title;     // e.g. "Safety Map, cuboid 3, u = +x"
  std::string subtitle;  // e.g. "PUMA 560 with a 2 kg payload; omega free"
  std::vector<Series> series;
  std::vector<std::string> iso_regions;   // body_regions() names
  std::vector<PressureContact> contacts;  // the points' contacts
  ContactType contact = ContactType::kTransient;
  // Axis ranges; default: the data (and the curves over the mass range). Rounded out to whole
  // decades either way; points outside are clipped and counted in the note.
  std::optional<std::array<double, 2>> mass_range_kg, velocity_range_mps;
  int width = 800, height = 560;
};

/// Throws InvalidInput for an unknown region, series of unequal lengths, a bad range or size.
/// Points with a non-finite or non-positive mass or velocity are skipped and counted in a note.
std::string safety_map_svg(const SafetyMapPlot& plot);

/// What `safetymap plot --cuboid` draws, locally or from server data alike.
struct CuboidFigure {
  std::string robot_name;
  int cuboid = 0;
  std::string direction_label;  // direction_label(u)
  Series payload_free;          // map_series(map, cuboid, direction)
  std::optional<double> payload_mass_kg;
  std::vector<Series> payload_points;  // "tip" first, then each point of interest
  bool velocities_at_points = false;   // the payload series use omega_free at each point
  std::vector<std::string> iso_regions;
  std::vector<PressureContact> contacts;  // of the points of interest and the leading point
  ContactType contact = ContactType::kTransient;
};

/// Title, subtitle and series (the payload tip is named "payload tip") of that figure.
SafetyMapPlot cuboid_plot(const CuboidFigure& figure);

/// One figure per cuboid, indexed like map.cuboids (NaN: no data).
struct CuboidValues {
  std::vector<double> values;
  std::string label;  // e.g. "allowed velocity (chest, median)"
  std::string unit;   // e.g. "m/s"
};

enum class Statistic { kMin, kP05, kMedian, kP95, kMax };
enum class MapFigure { kReflectedMass, kOmegaZero, kOmegaFree };

/// A statistic of the payload-free map's summaries in direction d, per cuboid.
CuboidValues map_cuboid_values(const SafetyMap& map, int direction, MapFigure figure,
                               Statistic stat);

/// A statistic of the allowed velocity min(v_robot, v_safe) of `region` at `point` ("tip" or a
/// point of interest) in direction d of a payload query, per cuboid; NaN for cuboids the query
/// did not evaluate. Throws InvalidInput if no cell has that point and region.
CuboidValues allowed_velocity_values(const SafetyMap& map, const PayloadMapResult& result,
                                     int direction, std::string_view point, std::string_view region,
                                     Statistic stat);

/// How a projection collapses the hidden axis: several cuboids fall into one projected cell.
enum class Reduce { kMin, kMax };
enum class ColourScale { kAuto, kLinear, kLog };  // auto: log if all > 0 and max/min >= 30

struct GridPlot {
  std::string title;     // e.g. "Allowed velocity, chest, u = +x"
  std::string subtitle;  // the reduction sentence is added after it
  CuboidValues values;
  Reduce reduce = Reduce::kMin;  // min: conservative for velocities; max: for masses
  ColourScale scale = ColourScale::kAuto;
  std::optional<int> highlight;  // cuboid outlined in every panel (the Safety Map's cuboid)
  int width = 800, height = 560;
};

/// One SVG with three panels (XY top view, XZ front view, YZ side view) at one common scale;
/// each projected cell is coloured by the reduced value, labelled with the id of the cuboid
/// that gives it, and lists all its cuboids in a tooltip and a data-cuboids attribute.
/// Throws InvalidInput if values.size() differs from the number of cuboids.
std::string grid_projections_svg(const SafetyMap& map, const GridPlot& plot);

/// "+x", "-z" for axis directions, else "(0.707, 0.707, 0)".
std::string direction_label(const Vec3& u);

}  // namespace safetymap::exporting

namespace safetymap::exporting {

/// One point's speed along a trajectory against its permitted speed (CheckTrajectory).
struct SpeedCurve {
  std::string point;    // "tip", a point of interest, "leading" or a link's LINK:POINT
  std::string regions;  // the regions it is compared with, for the label
  std::vector<double> t_s, speed_mps;
  std::vector<double> permitted_mps;  // NaN: no motion there (no permitted speed)
  std::string link = {};  // a link's checked point: its link (grouped per link); else empty
};

/// Speed against permitted speed along a trajectory: one panel per point, time on the x axis,
/// the speed as a solid line, the permitted speed dashed (broken where the point does not
/// move), and each sample above its permitted speed marked (a panel's data-over counts them).
/// A link's checked points share one panel (data-link), drawn only for a link that limits
/// somewhere (its point has the largest ratio of all points at a sample): at each sample, its
/// point with the largest ratio. The links that never limit are named in one line.
struct TrajectoryPlot {
  std::string title;     // e.g. "Trajectory speeds, puma560"
  std::string subtitle;  // e.g. "ISO/TS 15066 scaling 0.65, limited by tip on chest at 0.4 s"
  std::vector<SpeedCurve> points;
  int width = 800, panel_height = 180;
};

/// Throws InvalidInput for no points, curves of unequal lengths, fewer than 2 samples, times
/// that are not increasing, a negative or non-finite speed, or a bad size.
std::string trajectory_svg(const TrajectoryPlot& plot);

/// One checked point of a time-optimal timing, per grid point.
struct TimingCurve {
  std::string point;              // "tip", a point of interest, "leading" or a link's LINK:POINT
  std::string regions;            // the regions it is compared with, for the label
  std::vector<double> speed_mps;  // s-dot times its speed at s-dot = 1
  std::vector<double> permitted_mps;  // NaN: no motion there
  std::vector<double> sdot_bound;     // permitted speed / speed at s-dot = 1; NaN: none
  std::string link = {};  // a link's checked point: its link (grouped per link); else empty
};

/// A time-optimal timing (check-trajectory --time-optimal --plot): one panel with every point's
/// speed (solid) against its permitted speed (dashed) along t, one with s-dot (solid) against
/// each point's bound (dashed) and the joint velocities' bound (dotted) along s. Every polyline
/// carries its exact numbers in data-values; a series is broken where it is NaN. A link's
/// checked points are drawn as one curve (data-point: the link): at each grid point, its point
/// with the smallest s-dot bound. Each link that limits somewhere (the smallest bound of all
/// points at a grid point is its own) has its own panel (data-panel="link", data-link) with
/// that point's speed and permitted speed, and its bound in the s-dot panel; the links that
/// never limit are named in one line.
struct TimeOptimalPlot {
  std::string title, subtitle;
  std::vector<double> s, t_s, sdot;      // per grid point
  std::vector<double> joint_sdot_bound;  // NaN: no joint moves
  std::vector<TimingCurve> points;
  int width = 800, panel_height = 220;
};

/// Throws InvalidInput for fewer than 2 grid points, series of other lengths, s or t not finite
/// or going back, an s-dot negative or not finite, or a bad size.
std::string time_optimal_svg(const TimeOptimalPlot& plot);

}  // namespace safetymap::exporting
