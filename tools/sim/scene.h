// The simulator's analytic scene: extruded buildings, trees and moving buses, with ray casting
// (LiDAR, GNSS blockage) and one-bounce specular reflections by the image method (GNSS).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "tools/sim/scenario.h"
#include "tools/sim/sim_interfaces.h"

namespace canyon::sim {

// A vertical rectangle: the edge a -> b on the ground, from z = 0 to height_m, with the
// horizontal unit normal pointing out of the solid it bounds.
struct Wall {
  Eigen::Vector2d a_m = Eigen::Vector2d::Zero();
  Eigen::Vector2d b_m = Eigen::Vector2d::Zero();
  double height_m = 0.0;
  Eigen::Vector2d normal = Eigen::Vector2d::Zero();
  int id = -1;  // building walls: index in Scene::walls(); bus sides: -(1 + 4 * bus + side)
};

// First intersection of origin + s dir (0 < s <= max_s) with the wall; false when none.
bool intersect_wall(const Wall& wall, const Eigen::Vector3d& origin, const Eigen::Vector3d& dir,
                    double max_s, double* s);

// Parameter interval [s0, s1] where origin o + s d is inside the tree's crown (sphere or
// cylinder); false when the line misses it. s0 may be negative (o inside or past the crown).
bool tree_crown_interval(const Tree& t, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                         double* s0, double* s1);

// A specular one-bounce path receiver <- wall <- satellite, for a satellite in the direction
// u (unit, scene ENU) far enough away for its wave to be plane over the scene.
struct Reflection {
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();      // reflection point on the wall
  Eigen::Vector3d arrival_dir = Eigen::Vector3d::Zero();  // unit, receiver -> reflection point
  Eigen::Vector3d normal =
      Eigen::Vector3d::Zero();  // the wall's (horizontal), towards the receiver
  double excess_m = 0.0;        // reflected minus direct path length
  double foliage_db = 0.0;      // tree loss along both legs
  int wall_id = -1;             // the (last-hit, for two bounces the first-hit-from-the-sky) wall
  int wall_id2 = -1;            // two bounces: the wall next to the receiver; -1 for one bounce
  bool bus = false;
};

// Image method for one wall, ignoring every other object: mirror the receiver p in the wall's
// plane (p' = p - 2 d n, d = (p - a).n > 0); the reflected ray is the straight line from the
// satellite to p', cutting the plane at R = p' + (d / (u.n)) u. It exists when u.n > 0 and R lies
// on the wall. Excess path = |R - p| - (R - p).u = 2 d (u.n). False when there is no such point.
bool image_reflection(const Wall& wall, const Eigen::Vector3d& p, const Eigen::Vector3d& u,
                      Reflection* out);

// Where a ray first meets a building facade (see Scene::first_facade_hit).
struct FacadeHit {
  double range_m = 0.0;                               // along the ray
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();  // on the facade, scene ENU
  int wall_id = -1;                                   // index in Scene::walls()
};

class Scene final : public RayCaster {
 public:
  explicit Scene(const Scenario& scenario);

  bool cast(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit, double max_range_m,
            double t_s, RayHit* hit) const override;

  // True when the segment origin + s dir, 0 < s <= max_s, meets a building or a bus (trees
  // attenuate GNSS signals, they do not block them). Pass a huge max_s for a ray to the sky.
  bool blocked(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit, double max_s,
               double t_s) const;
  // First building facade met by origin + s dir, 0 < s <= max_s, seen through trees, buses and
  // roofs: where a satellite's ray from below the roofs enters the building that blocks it (the
  // point a LiDAR map must hold to call the satellite NLOS). False when no facade is met.
  bool first_facade_hit(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                        double max_s, FacadeHit* hit) const;
  // GNSS loss in dB of the trees crossed by the segment (see Tree::attenuation_db).
  double foliage_loss_db(const Eigen::Vector3d& origin_m, const Eigen::Vector3d& dir_unit,
                         double max_s) const;
  // Every unobstructed one-bounce reflection of a satellite in direction u at receiver p
  // (facades within max_distance_m, bus sides too when with_buses), appended to *out.
  void reflections(const Eigen::Vector3d& p, const Eigen::Vector3d& u, double t_s,
                   double max_distance_m, bool with_buses, std::vector<Reflection>* out) const;

  // Two-bounce specular paths satellite -> wall B -> wall A -> receiver between building facades
  // within max_distance_m of the receiver (the narrow-canyon NLOS mechanism). Double image:
  // p1 = p mirrored in A, p2 = p1 mirrored in B; the ray from the satellite to p2 must cross B on
  // the wall, its continuation to p1 must cross A on the wall, and all three legs must be clear.
  // Excess (far field) = (p - p2).u.
  void double_reflections(const Eigen::Vector3d& p, const Eigen::Vector3d& u, double t_s,
                          double max_distance_m, std::vector<Reflection>* out) const;

  const std::vector<Wall>& walls() const { return walls_; }
  // The four vertical sides of every bus at t_s (ids as in Wall::id).
  void bus_walls(double t_s, std::vector<Wall>* out) const;

  // Bus pose at t_s: centre on the ground and unit heading (for tests and the LiDAR half).
  struct BusPose {
    Eigen::Vector2d center_m = Eigen::Vector2d::Zero();
    Eigen::Vector2d heading = Eigen::Vector2d::UnitX();
    double half_length_m = 0.0, half_width_m = 0.0, height_m = 0.0;
  };
  std::vector<BusPose> buses_at(double t_s) const;

 private:
  enum class Kind : std::uint8_t { kBuilding, kTree };
  struct Object {
    Kind kind;
    int index;
  };
  struct BuildingGeom {
    std::vector<Eigen::Vector2d> poly;
    std::vector<int> wall_ids;
    double height_m = 0.0;
    float reflectivity = 0.5F;
    Eigen::Vector2d lo = Eigen::Vector2d::Zero(), hi = Eigen::Vector2d::Zero();
  };
  struct Bus {
    int lane = 0;
    double offset_m = 0.0;
  };
  // Per-lane constants, and the box every bus of the lane stays in (for a quick ray reject).
  struct LaneGeom {
    Eigen::Vector2d dir = Eigen::Vector2d::UnitX();
    double length_m = 1.0, inv_length = 1.0;
    Eigen::Vector2d lo = Eigen::Vector2d::Zero(), hi = Eigen::Vector2d::Zero();
    double height_m = 0.0;
  };

  bool hit_building(const BuildingGeom& b, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                    double max_s, RayHit* hit) const;
  bool hit_tree(const Tree& t, const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_s,
                double t_s, RayHit* hit) const;
  BusPose bus_pose(const Bus& b, double t_s) const;
  bool cast_buses(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_s, double t_s,
                  RayHit* hit) const;
  // Visits the grid cells along the ray's horizontal projection in order, calling
  // visit(object, s_cell_exit) until it returns false.
  template <typename Visit>
  void traverse(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_s,
                Visit&& visit) const;

  std::vector<BuildingGeom> buildings_;
  std::vector<Tree> trees_;
  std::vector<BusLane> lanes_;
  std::vector<Bus> buses_;
  std::vector<LaneGeom> lane_geom_;
  std::vector<Wall> walls_;
  double max_static_height_m_ = 0.0;
  // Uniform 2-D grid of object lists over the static objects' bounding box.
  double cell_m_ = 10.0;
  Eigen::Vector2d grid_lo_ = Eigen::Vector2d::Zero();
  int nx_ = 0, ny_ = 0;
  std::vector<std::vector<Object>> cells_;
};

}  // namespace canyon::sim
