// The processes of `mpirun -n N ct batch …`: MPI started only when ct was launched by an MPI launcher, so a plain
// `ct batch` (and every other command) never touches MPI. Built without MPI (CT_MPI=OFF), a launch by mpirun with
// more than one process is refused: every process would otherwise analyse every scan into the same folders.
#pragma once
#include <string>
#include <vector>

namespace ct::app {

class MpiShare {
 public:
  MpiShare();   // MPI_Init_thread (funneled) when launched by mpirun; ranks = 1 otherwise
  ~MpiShare();  // MPI_Finalize when it was started
  MpiShare(const MpiShare&) = delete;
  MpiShare& operator=(const MpiShare&) = delete;

  int rank() const { return rank_; }
  int ranks() const { return ranks_; }
  // Every process's `mine` on rank 0 (in rank order); an empty list on the others. Collective.
  std::vector<std::string> gather(const std::string& mine) const;
  // Rank 0's value on every process. Collective.
  int broadcast(int value) const;

 private:
  int rank_ = 0, ranks_ = 1;
  bool started_ = false;
};

}  // namespace ct::app
