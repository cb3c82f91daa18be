#pragma once

// The parts of a mesh sweep beyond sweep.yaml (docs/mesh.md): the lights table, the held-out and
// relight tables of truth/, and vertex frames (EXR files whose data window is N x 1, pixel i =
// vertex i). sweep.yaml itself is read by LoadSweepManifest (storage/sweep_manifest.h), whose
// `kind`, `mesh` and `lights` fields say that a sweep is a mesh sweep.
//
//   lights.csv          frame,vertex,x_mm,y_mm,z_mm      (frame: index in the sorted frame list)
//   truth/heldout.csv   id,vertex,x_mm,y_mm,z_mm
//   truth/relight.csv   id,x_mm,y_mm,z_mm,power
//
// Every reader throws DataError "PATH: line N: ..." for a malformed row, a duplicate frame or id,
// an index out of range or an empty table, and "PATH: cannot be read" when it cannot open it.

#include "model/mesh.h"

#include <string>
#include <vector>

namespace lucent {

// Where the laser hit in one frame (lights.csv), or a held-out laser position (id for frame).
struct MeshLightRow {
  // Frame index in the sorted frame list (lights.csv), or the held-out id 0..9999.
  int frame = 0;
  // The lit vertex.
  int vertex = 0;
  // The spot on the surface in mm (the lit vertex's position).
  Vec3 position_mm{0, 0, 0};
};

std::ostream& operator<<(std::ostream& os, const MeshLightRow& row);

// A point light of truth/relight.csv.
struct RelightRow {
  // 0..9999 (its truth frame is truth/relight/NNNN.exr).
  int id = 0;
  PointLight light;
};

std::ostream& operator<<(std::ostream& os, const RelightRow& row);

// lights.csv / truth/heldout.csv: `first_column` is "frame" or "id" (the header names it);
// vertices must be below num_vertices.
std::vector<MeshLightRow> ReadMeshLightsCsv(const std::string& path,
                                            const std::string& first_column,
                                            int num_vertices);
void WriteMeshLightsCsv(const std::string& path,
                        const std::string& first_column,
                        const std::vector<MeshLightRow>& rows);

std::vector<RelightRow> ReadRelightCsv(const std::string& path);
void WriteRelightCsv(const std::string& path, const std::vector<RelightRow>& rows);

}  // namespace lucent
