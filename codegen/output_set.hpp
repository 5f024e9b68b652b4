// The output set of one generation: the files nmpc-codegen writes into an
// output folder, replaced as a whole (all files or none).
//
// Layout: the output folder OUT is a symbolic link to a sibling directory
// ".OUT.nmpc-set-<pid>-<k>" holding one complete set. A new set is written into
// a fresh sibling directory and the link is replaced by a single rename(2), so a
// reader (the build) sees the old set or the new one, never a mix, even when
// the generator fails or is killed midway. An unchanged file of the new set is
// a hard link to the old set's (same inode: its build timestamp is kept), and
// when nothing changed nothing is touched.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace codegen {

struct GeneratedFile {
  std::string name;  // file name inside the output folder
  std::string contents;
};

// The output folder cannot be read, replaced or written.
class OutputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Replaces the set in `dir` by `files`.
// Preconditions: the names are distinct plain file names (no '/'). `dir` is
// missing, a link made by this function, or a directory holding only generated
// files (names ending in _model.hpp, _model.cpp, _solver.h or _solver.cpp: an
// earlier generator's folder, or the empty one a build tool creates for its
// outputs); anything else is refused with OutputError and left alone.
// On failure: OutputError, the old set intact and no temporary left behind.
// Temporaries of a generator that was killed are removed by the next run.
void write_output_set(const std::string& dir, const std::vector<GeneratedFile>& files);

}  // namespace codegen
