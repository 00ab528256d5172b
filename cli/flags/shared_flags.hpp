#pragma once
// Flags that local and remote commands share, with one spelling, one help text and one parser:
// the payload and its points of interest, the contact type and the map parameters.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "cli/flags/cli_args.hpp"
#include "core/biomech/iso_ts_15066.hpp"
#include "core/model/link_shapes.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/payload/payload.hpp"

namespace safetymap::client {

/// --payload-mass, --payload-com, --payload-inertia, one shape flag (--payload-box,
/// --payload-cylinder, --payload-sphere, --payload-hull), --payload-contact and the repeatable
/// --poi [NAME=]x,y,z[@LOCATION:AREA_CM2].
const std::vector<FlagSpec>& payload_flags();

/// The payload of --payload-mass/--payload-com/--payload-inertia, none when no flag is given.
/// Throws UsageError when --payload-com or --payload-inertia come without --payload-mass, or a
/// value is malformed (naming the flag). Points are not included: see points_from.
std::optional<Payload> payload_from(const Args& args);

/// --poi x,y,z or --poi NAME=x,y,z (tip axes), each optionally with @LOCATION:AREA_CM2; unnamed
/// points are poi0, poi1, ...
std::vector<PointOfInterest> points_from(const Args& args);

/// The contacts of --poi ...@LOCATION:AREA_CM2 and --payload-contact, in that order (the curves a
/// Safety Map picture draws besides the --region ones).
std::vector<PressureContact> pressure_contacts_from(const Args& args);

/// The configurations of --q v1,v2,... or of --q-file FILE (one per line; blank lines and
/// lines starting with '#' skipped), each with `dof` values (any number when dof is 0).
/// Throws UsageError naming the flag, or the file and line.
std::vector<VecX> configurations_from(const Args& args, int dof = 0);

/// --json / --csv: at most one of them.
struct OutputFormat {
  bool json = false;
  bool csv = false;
};
OutputFormat output_format_from(const Args& args);

/// --contact transient (default) | quasi_static.
ContactType contact_from(const Args& args);
/// --method of a query (default exact): only the methods a query accepts.
UpdateMethod query_method_from(const Args& args);

/// --samples, --seed, --cuboid-side, --direction, --reference-point, --bounds-min/--bounds-max
/// and the refinement flags: the parameters that identify a map.
const std::vector<FlagSpec>& map_param_flags();

/// --link-capsule LINK=RADIUS[,x1,y1,z1,x2,y2,z2] and --link-region LINK=REGION[,REGION] (both
/// repeatable): the robot's link options (issue #26).
const std::vector<FlagSpec>& link_flags();
/// The link options of link_flags(). Throws UsageError naming the flag and the text.
LinkOptions link_options_from(const Args& args);

/// --package-path NAME=DIR (repeatable), --max-hull-vertices N and --require-shapes: how the
/// URDF's <collision> meshes are read (issue #26).
const std::vector<FlagSpec>& mesh_flags();
/// Reads the <collision> meshes of the links that the chain of `urdf_text` with `options`
/// moves into `links` (a hull for each mesh read, the reason for each other), as mesh_flags
/// say; `urdf_path` is the URDF's file (relative mesh paths start at its directory). Nothing
/// to read without a <mesh> element, or when the chain cannot be built here (the server then
/// names the error). Throws UsageError naming the flag for a malformed one, and with
/// --require-shapes for any mesh not read (each with its reason).
void read_collision_meshes_into(const Args& args, const std::string& urdf_text,
                                const std::string& urdf_path, UrdfOptions options,
                                LinkOptions& links);

/// --qd v1,...,vn: joint velocities for the whole-arm figures of a query (none when not given).
std::optional<VecX> joint_velocities_from(const Args& args);

/// Appends `more` to `flags`.
std::vector<FlagSpec> concat(std::vector<FlagSpec> flags, const std::vector<FlagSpec>& more);

/// After a registration under `requested` answered robot `stored_id` named `stored_name`: empty
/// when that is its name, else the line saying that the robot (the same content, whose maps
/// are shared) now also answers to `requested`.
std::string added_name_note(const std::string& requested, std::int64_t stored_id,
                            const std::string& stored_name);

}  // namespace safetymap::client
