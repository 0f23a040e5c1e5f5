// The processes of `mpirun -n N ct batch …`: MPI started only when ct was launched by an MPI launcher, so a plain
// `ct batch` (and every other command) never touches MPI. Built without MPI (CT_MPI=OFF), a launch by mpirun with
// more than one process is refused: every process would otherwise analyse every scan into the same folders; the
// other commands refuse such a launch in any build (mpi_launch_size, in on_run).
// Waiting processes sleep between polls (a finished process must not spin a core that another still works on).
#pragma once
#include <string>
#include <vector>

namespace ct::app {

// The process count an MPI launcher announces (Open MPI's mpirun, PMI / PMIx launchers such as MPICH's and
// Slurm's); 0 when ct was not launched by one.
int mpi_launch_size();

class MpiShare {
 public:
  MpiShare();   // MPI_Init_thread (funneled) when launched by mpirun; ranks = 1 otherwise
  ~MpiShare();  // MPI_Finalize when it was started; MPI_Abort instead while an exception unwinds that the processes
                // did not agree on (leaving_together): no process waits forever for one that left
  MpiShare(const MpiShare&) = delete;
  MpiShare& operator=(const MpiShare&) = delete;

  int rank() const { return rank_; }
  int ranks() const { return ranks_; }
  // Every process's `mine` on rank 0 (in rank order); an empty list on the others. Collective.
  std::vector<std::string> gather(const std::string& mine) const;
  // Rank 0's value on every process. Collective.
  int broadcast(int value) const;
  // Every process has agreed to leave now (a common exit code after broadcast): the exception that carries that code
  // out is not a reason to abort.
  void leaving_together() const { together_ = true; }

 private:
  int rank_ = 0, ranks_ = 1;
  bool started_ = false;
  mutable bool together_ = false;
};

}  // namespace ct::app
