#include "mpi_share.hpp"

#include <cstdlib>

#include <fmt/core.h>

#include "ct/error.hpp"

#ifdef CT_WITH_MPI
#include <mpi.h>
#endif

namespace ct::app {

namespace {

// The process count an MPI launcher announces (Open MPI's mpirun, PMI / PMIx launchers such as MPICH's and Slurm's),
// 0 when not launched by one.
int launcher_size() {
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"})
    if (const char* v = std::getenv(var)) return std::atoi(v);
  return std::getenv("PMIX_RANK") ? 1 : 0;
}

}  // namespace

#ifdef CT_WITH_MPI

namespace {
void check(int rc, const char* call) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw ResourceError(fmt::format("MPI: {} failed: {}", call, std::string(msg, static_cast<std::size_t>(len))));
}
}  // namespace

MpiShare::MpiShare() {
  if (launcher_size() == 0) return;
  int provided = 0;
  check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  started_ = true;
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
  check(MPI_Comm_size(MPI_COMM_WORLD, &ranks_), "MPI_Comm_size");
}

MpiShare::~MpiShare() {
  if (started_) MPI_Finalize();
}

std::vector<std::string> MpiShare::gather(const std::string& mine) const {
  if (ranks_ == 1) return {mine};
  const int len = static_cast<int>(mine.size());
  std::vector<int> lens(rank_ == 0 ? static_cast<std::size_t>(ranks_) : 0), offsets(lens.size());
  check(MPI_Gather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "MPI_Gather");
  std::string all;
  if (rank_ == 0) {
    long long total = 0;
    for (std::size_t r = 0; r < lens.size(); ++r) {
      offsets[r] = static_cast<int>(total);
      total += lens[r];
    }
    if (total > 0x7fffffff) throw ResourceError("MPI: the batch records exceed 2 GiB");
    all.resize(static_cast<std::size_t>(total));
  }
  check(MPI_Gatherv(mine.data(), len, MPI_CHAR, all.data(), lens.data(), offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD),
        "MPI_Gatherv");
  std::vector<std::string> parts;
  for (std::size_t r = 0; r < lens.size(); ++r)
    parts.push_back(all.substr(static_cast<std::size_t>(offsets[r]), static_cast<std::size_t>(lens[r])));
  return parts;
}

int MpiShare::broadcast(int value) const {
  if (ranks_ > 1) check(MPI_Bcast(&value, 1, MPI_INT, 0, MPI_COMM_WORLD), "MPI_Bcast");
  return value;
}

#else  // built without MPI

MpiShare::MpiShare() {
  if (launcher_size() > 1)
    throw ParameterError(fmt::format("ct was launched as {} MPI processes but built without MPI (configure with "
                                     "-DCT_MPI=ON, or run ct batch without mpirun)",
                                     launcher_size()));
}
MpiShare::~MpiShare() = default;
std::vector<std::string> MpiShare::gather(const std::string& mine) const { return {mine}; }
int MpiShare::broadcast(int value) const { return value; }

#endif

}  // namespace ct::app
