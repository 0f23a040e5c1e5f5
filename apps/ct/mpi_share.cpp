#include "mpi_share.hpp"

#include "commands.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <exception>
#include <thread>

#include <fmt/core.h>

#include "ct/error.hpp"

#ifdef CT_WITH_MPI
#include <mpi.h>
#endif

namespace ct::app {

void refuse_parallel_launch(const std::string& command) {
  if (command == "batch" || mpi_launch_size() <= 1) return;
  throw ParameterError(fmt::format("ct {} was launched as {} MPI processes: only ct batch shares its work between "
                                   "processes (the others would each write the same files); run it without mpirun",
                                   command, mpi_launch_size()));
}

int mpi_launch_size() {
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"})
    if (const char* v = std::getenv(var)) return std::atoi(v);
  return std::getenv("PMIX_RANK") ? 1 : 0;
}

#ifdef CT_WITH_MPI

namespace {
// Waits for a non-blocking collective, sleeping between polls (a blocking call spins a core in Open MPI).
void wait_sleeping(MPI_Request& req) {
  int done = 0;
  while (true) {
    if (MPI_Test(&req, &done, MPI_STATUS_IGNORE) != MPI_SUCCESS || done) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

void check(int rc, const char* call) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw ResourceError(fmt::format("MPI: {} failed: {}", call, std::string(msg, static_cast<std::size_t>(len))));
}
}  // namespace

MpiShare::MpiShare() {
  if (mpi_launch_size() == 0) return;
  int provided = 0;
  check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  started_ = true;
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
  check(MPI_Comm_size(MPI_COMM_WORLD, &ranks_), "MPI_Comm_size");
}

MpiShare::~MpiShare() {
  if (!started_) return;
  if (std::uncaught_exceptions() > 0 && ranks_ > 1 && !together_) MPI_Abort(MPI_COMM_WORLD, 1);  // others may wait
  MPI_Finalize();
}

std::vector<std::string> MpiShare::gather(const std::string& mine) const {
  if (ranks_ == 1) return {mine};
  const int len = static_cast<int>(std::min<std::size_t>(mine.size(), 0x7fffffff / static_cast<std::size_t>(ranks_)));
  std::vector<int> lens(rank_ == 0 ? static_cast<std::size_t>(ranks_) : 0), offsets(lens.size());
  MPI_Request req;
  check(MPI_Igather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, MPI_COMM_WORLD, &req), "MPI_Igather");
  wait_sleeping(req);
  std::string all;
  if (rank_ == 0) {
    int total = 0;  // ≤ ranks × (2³¹ − 1) / ranks: each part is cut to its share of an int (parts are a few kB)
    for (std::size_t r = 0; r < lens.size(); ++r) {
      offsets[r] = total;
      total += lens[r];
    }
    all.resize(static_cast<std::size_t>(total));
  }
  check(MPI_Igatherv(mine.data(), len, MPI_CHAR, all.data(), lens.data(), offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD,
                     &req),
        "MPI_Igatherv");
  wait_sleeping(req);
  std::vector<std::string> parts;
  for (std::size_t r = 0; r < lens.size(); ++r)
    parts.push_back(all.substr(static_cast<std::size_t>(offsets[r]), static_cast<std::size_t>(lens[r])));
  return parts;
}

int MpiShare::broadcast(int value) const {
  if (ranks_ == 1) return value;
  MPI_Request req;
  check(MPI_Ibcast(&value, 1, MPI_INT, 0, MPI_COMM_WORLD, &req), "MPI_Ibcast");
  wait_sleeping(req);
  return value;
}

#else  // built without MPI

MpiShare::MpiShare() {
  if (mpi_launch_size() > 1)
    throw ParameterError(fmt::format("ct was launched as {} MPI processes but built without MPI (configure with "
                                     "-DCT_MPI=ON, or run ct batch without mpirun)",
                                     mpi_launch_size()));
}
MpiShare::~MpiShare() = default;
std::vector<std::string> MpiShare::gather(const std::string& mine) const { return {mine}; }
int MpiShare::broadcast(int value) const { return value; }

#endif

}  // namespace ct::app
