#include "storage/vdb_volume.h"

#include "storage/errors.h"

#include <openvdb/io/File.h>
#include <openvdb/openvdb.h>
#include <openvdb/tools/Dense.h>

#include <mutex>

namespace lucent {

namespace {

// openvdb::initialize() registers the grid types; once per process is enough.
void InitializeOpenVdb() {
  static std::once_flag once;
  std::call_once(once, [] { openvdb::initialize(); });
}

// Dense XYZ layout (x fastest) matches DenseGrid::values.
using DenseXyz = openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ>;

}  // namespace

std::ostream& operator<<(std::ostream& os, const DenseGrid& grid) {
  return os << "DenseGrid{" << grid.name << " " << grid.nx << "x" << grid.ny << "x" << grid.nz
            << " voxel " << grid.voxel_mm << " mm, origin (" << grid.origin_mm[0] << ", "
            << grid.origin_mm[1] << ", " << grid.origin_mm[2] << ") mm, background "
            << grid.background << "}";
}

void WriteVdbGrids(const std::string& path,
                   int count,
                   const std::function<DenseGrid(int)>& make_grid) {
  InitializeOpenVdb();
  openvdb::GridPtrVec out;
  for (int i = 0; i < count; ++i) {
    const DenseGrid g = make_grid(i);
    if (g.values.size() != static_cast<size_t>(g.nx) * g.ny * g.nz) {
      throw DataError(path + ": grid '" + g.name + "' has " + std::to_string(g.values.size()) +
                      " values for " + std::to_string(g.nx) + "x" + std::to_string(g.ny) + "x" +
                      std::to_string(g.nz) + " voxels");
    }
    openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(g.background);
    openvdb::math::Transform::Ptr xform =
        openvdb::math::Transform::createLinearTransform(g.voxel_mm);
    xform->postTranslate(openvdb::Vec3d(g.origin_mm[0] + 0.5 * g.voxel_mm,
                                        g.origin_mm[1] + 0.5 * g.voxel_mm,
                                        g.origin_mm[2] + 0.5 * g.voxel_mm));
    grid->setTransform(xform);
    grid->setName(g.name);
    grid->setGridClass(openvdb::GRID_FOG_VOLUME);
    if (!g.values.empty()) {
      const openvdb::CoordBBox bbox(openvdb::Coord(0, 0, 0),
                                    openvdb::Coord(g.nx - 1, g.ny - 1, g.nz - 1));
      // copyFromDense wants a non-const pointer but only reads it.
      DenseXyz dense(bbox, const_cast<float*>(g.values.data()));
      openvdb::tools::copyFromDense(dense, *grid, /*tolerance=*/0.0f);
    }
    grid->insertMeta("lucent_nx", openvdb::Int32Metadata(g.nx));
    grid->insertMeta("lucent_ny", openvdb::Int32Metadata(g.ny));
    grid->insertMeta("lucent_nz", openvdb::Int32Metadata(g.nz));
    out.push_back(grid);
  }
  try {
    openvdb::io::File file(path);
    file.write(out);
    file.close();
  } catch (const openvdb::Exception& e) {
    throw DataError(path + ": cannot write the volume (" + e.what() + ")");
  }
}

std::vector<std::string> VdbGridNames(const std::string& path) {
  InitializeOpenVdb();
  std::vector<std::string> names;
  try {
    openvdb::io::File file(path);
    file.open(/*delayLoad=*/false);
    for (auto it = file.beginName(); it != file.endName(); ++it) names.push_back(*it);
    file.close();
  } catch (const openvdb::Exception& e) {
    throw DataError(path + ": cannot read as a .vdb file (" + e.what() + ")");
  }
  return names;
}

std::vector<DenseGrid> ReadVdbGrids(const std::string& path) {
  InitializeOpenVdb();
  openvdb::GridPtrVecPtr grids;
  try {
    openvdb::io::File file(path);
    file.open(/*delayLoad=*/false);
    grids = file.getGrids();
    file.close();
  } catch (const openvdb::Exception& e) {
    throw DataError(path + ": cannot read as a .vdb file (" + e.what() + ")");
  }
  std::vector<DenseGrid> out;
  for (const openvdb::GridBase::Ptr& base : *grids) {
    openvdb::FloatGrid::Ptr grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
    if (!grid) {
      throw DataError(path + ": grid '" + base->getName() + "' is a " + base->valueType() +
                      " grid, expected float");
    }
    if (!grid->transform().isLinear() || !grid->hasUniformVoxels()) {
      throw DataError(path + ": grid '" + grid->getName() +
                      "' needs a linear transform with cubic voxels");
    }
    DenseGrid g;
    g.name = grid->getName();
    g.background = grid->background();
    g.voxel_mm = grid->voxelSize()[0];
    openvdb::CoordBBox bbox;
    const auto nx = grid->getMetadata<openvdb::Int32Metadata>("lucent_nx");
    const auto ny = grid->getMetadata<openvdb::Int32Metadata>("lucent_ny");
    const auto nz = grid->getMetadata<openvdb::Int32Metadata>("lucent_nz");
    if (nx && ny && nz) {
      if (nx->value() > 0 && ny->value() > 0 && nz->value() > 0) {
        bbox =
            openvdb::CoordBBox(openvdb::Coord(0, 0, 0),
                               openvdb::Coord(nx->value() - 1, ny->value() - 1, nz->value() - 1));
      }
    } else {
      bbox = grid->evalActiveVoxelBoundingBox();
    }
    const openvdb::Vec3d corner = grid->indexToWorld(
        openvdb::Vec3d(bbox.min().x(), bbox.min().y(), bbox.min().z()) - openvdb::Vec3d(0.5));
    g.origin_mm = {corner.x(), corner.y(), corner.z()};
    if (!bbox.empty()) {
      const openvdb::Coord dim = bbox.dim();
      g.nx = dim.x();
      g.ny = dim.y();
      g.nz = dim.z();
      if (static_cast<double>(g.nx) * g.ny * g.nz > 1e9) {
        throw DataError(path + ": grid '" + g.name + "' is too large to sample densely");
      }
      g.values.assign(static_cast<size_t>(g.nx) * g.ny * g.nz, g.background);
      DenseXyz dense(bbox, g.values.data());
      openvdb::tools::copyToDense(*grid, dense);
    }
    out.push_back(std::move(g));
  }
  return out;
}

}  // namespace lucent
