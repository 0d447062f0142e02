// Real building models into the simulator's scene: Google Earth KML footprints and OBJ LOD1 meshes.
//
// Both importers return the scene's extruded prisms (Building, scenario.h) in the scene frame:
// local ENU with its origin on the ground at origin_llh = (lat_rad, lon_rad, h_m), h WGS84
// ellipsoidal, z = 0 being that ground. A building's height_m is its roof's ellipsoidal height
// minus the origin's ground height, so its walls reach down to the ground plane the vehicle drives
// on even where the model's own base (terrain) is higher or lower; buildings whose roof lies at or
// below that ground are dropped (counted).
#pragma once

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/result.h"
#include "tools/sim/scenario.h"

namespace canyon::sim {

struct ImportedBuilding {
  Building building;          // scene frame, counter-clockwise footprint, height above z = 0
  std::string name;           // KML Placemark name; OBJ: "component N" (1-based)
  double roof_h_m = 0.0;      // WGS84 ellipsoidal
  double base_h_m = 0.0;      // WGS84 ellipsoidal model base (OBJ: lowest vertex); KML: NaN
  double own_height_m = 0.0;  // roof - model base (OBJ); KML: NaN
  int source_line = 0;        // line of the KML <coordinates> / first OBJ face of the prism
};

struct ImportReport {
  std::vector<ImportedBuilding> buildings;
  int placemarks = 0;         // KML Placemarks seen
  int rings = 0;              // KML footprint rings read (outer boundaries and LineStrings)
  int rings_closed_here = 0;  // KML rings whose last vertex did not repeat the first
  int components = 0;         // OBJ connected components (prisms or groups of touching ones)
  int faces = 0;              // OBJ faces read (triangles after fan splitting)
  int below_ground = 0;       // dropped: roof at or below the origin's ground
  int degenerate = 0;         // dropped: footprint with < 3 distinct vertices or no area
  std::vector<Building> scene_buildings() const;
};

// Google Earth KML 2.2 (any namespace prefix, any whitespace): every Placemark's LineString and
// every Polygon's outerBoundaryIs ring is one prism (inner boundaries = courtyards are filled).
// Vertices are "lon,lat[,h]" in degrees and metres. altitudeMode absolute: h is the roof height;
// PolyU's 3D-mapping models (shared/data hk_tst_whampoa_3d_building_kml, SOURCES.md) feed these
// values straight into a WGS84 geodetic -> ECEF conversion with the wall foot at h = 0, i.e. they
// are WGS84 ellipsoidal roof heights, and that is how they are read here (KML proper says metres
// above MSL; in Hong Kong the two differ by only a few metres). relativeToGround: h is the height
// above the ground and becomes height_m directly. clampToGround (the KML default) carries no
// height and is an error. The roof height is the highest vertex of the ring. Open rings are
// closed. `.gz` files are inflated. Errors name the file, the line and the reason.
Result<ImportReport> read_kml_buildings(const std::string& path, const Eigen::Vector3d& origin_llh);
Result<std::vector<Building>> import_kml(const std::string& path,
                                         const Eigen::Vector3d& origin_llh);
// The same on text already in memory; `path` only names it in errors.
Result<ImportReport> parse_kml_buildings(std::string_view text, const std::string& path,
                                         const Eigen::Vector3d& origin_llh);

// Projected coordinate systems import_obj understands.
// JGD2011 / Japan Plane Rectangular CS I..XIX (EPSG 6669..6687): transverse Mercator on GRS80,
// k0 0.9999, false easting/northing 0 at the zone's origin (the 19 origins published by GSI,
// MLIT notice no. 9 of 2002). JGD2011 is an ITRF2008 realisation, within a few cm of WGS84: the
// two are not distinguished here. WGS 84 / UTM zone N north (EPSG 32601..32660) and south
// (32701..32760): k0 0.9996, false easting 500 km, false northing 0 / 10,000 km.
struct ProjectedCrs {
  int epsg = 0;
  double lat0_deg = 0.0, lon0_deg = 0.0;  // origin of the projection
  double k0 = 1.0;
  double false_easting_m = 0.0, false_northing_m = 0.0;
};
Result<ProjectedCrs> projected_crs(int epsg);
// Grid (easting, northing) -> geodetic (lat_deg, lon_deg) and back.
Eigen::Vector2d grid_to_geodetic_deg(const ProjectedCrs& crs, double easting_m, double northing_m);
Eigen::Vector2d geodetic_to_grid(const ProjectedCrs& crs, double lat_deg, double lon_deg);

// Wavefront OBJ LOD1 meshes (PLATEAU): `v x y z` with x = easting, y = northing in `epsg` and z an
// orthometric height (Japan: T.P.), `f` faces (v, v/vt, v/vt/vn, v//vn, negative indices;
// polygons split into fans); other statements are ignored. Triangles sharing vertices (welded at
// 1 mm) form connected components; inside a component the upward-facing faces are grouped by
// their height (LOD1 roofs are flat; a stepped block has one group per tier), and each group's
// boundary edges (edges used by exactly one of its faces) chain into rings: counter-clockwise
// rings are footprints (the exact outline, L-shaped blocks included), clockwise ones are holes
// (filled). The roof's ellipsoidal height is z + geoid_offset_m: no geoid grid is installed, so
// the undulation N = h - H of the area is a parameter. For the PLATEAU Tokyo sample (mesh
// 53394603, 35.67 N 139.79 E) GSIGEO2011 gives N ~ 36.7 m (kTokyoPlateauGeoidOffsetM).
inline constexpr double kTokyoPlateauGeoidOffsetM = 36.7;
Result<ImportReport> read_obj_buildings(const std::string& path, int epsg,
                                        const Eigen::Vector3d& origin_llh, double geoid_offset_m);
Result<std::vector<Building>> import_obj(const std::string& path, int epsg,
                                         const Eigen::Vector3d& origin_llh, double geoid_offset_m);
Result<ImportReport> parse_obj_buildings(std::string_view text, const std::string& path, int epsg,
                                         const Eigen::Vector3d& origin_llh, double geoid_offset_m);

}  // namespace canyon::sim
